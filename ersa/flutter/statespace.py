"""Linear flutter analysis by the eigenvalues of the linearised state-space model.

The closed-loop CasADi model is linearised about an equilibrium by its Jacobians (with
the aerodynamic lag states), wrapped as a :class:`control.StateSpace`, and its
eigenvalues are swept over the wind speed v. Flutter is the root of max Re λ(v) = 0 over
the oscillating eigenvalues, static divergence a sign change of det A(v) (a real root
crossing zero), each refined inside the first bracket of the sweep. States that only
integrate (:func:`coupled_states`) and speed-independent first integrals (a free arm's
momentum, :func:`conserved_reduction`) carry structural zero roots, neutral: they are left
out, and the coordinates left without a state are ``details["free_coordinates"]``.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import weakref
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from ersa.errors import InputError
from ersa.flutter.modes import (
    base_name,
    first_crossing,
    lag_participation,
    mass_matrix,
    mode_labels,
    oscillatory_growth,
)
from ersa.flutter.tracking import Modes, track_sweep
from ersa.models.linear import closed_loop, forced
from ersa.models.system import BridgeModel

if TYPE_CHECKING:
    import control

def operating_point(model: BridgeModel, gamma: float | None = None) -> np.ndarray:
    """The equilibrium to linearise about: all zero, with the damper's arm or rotor
    angles (coordinates named ``gamma*``) at ``gamma`` [rad] if given.

    For ERA, γ = 0 (arms horizontal, ρ = cos γ = 1) makes the gain K1; γ = π gives K2.
    """
    x0 = model.initial_state()
    if gamma is not None and not (math.isfinite(gamma) and abs(gamma) <= 2 * math.pi):
        raise InputError(f"the arm angle must be finite and within one turn (|gamma| <= 2 pi), "
                         f"got {gamma}", "gamma")
    if gamma is not None:
        for name in model.coordinate_names:
            if name.startswith("gamma"):
                x0[model.index(name)] = gamma
    return x0


def state_matrices(model: BridgeModel, wind_speed: float, state: np.ndarray | None = None
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A = ∂f/∂x, B = ∂f/∂w (wind fluctuation) and the residual f at the point
    (:func:`ersa.models.linear.closed_loop`)."""
    return closed_loop(model, wind_speed, state)


def linearize(model: BridgeModel, wind_speed: float, state: np.ndarray | None = None
              ) -> control.StateSpace:
    """The linearised closed loop at mean wind speed v [m/s] as a ``control.StateSpace``.

    The input is the wind fluctuation v(t) [m/s], the outputs are all states (named as
    in ``model.state_names``).

    Examples
    --------
    >>> import ersa
    >>> from ersa.flutter import linearize
    >>> model = ersa.build_model(ersa.load_config(ersa.example_path()), None)
    >>> sys = linearize(model, 30.0)
    >>> sys.nstates, bool(max(sys.poles().real) < 0)
    (6, True)
    """
    import control  # slow to import (1 s): only where a caller asks for a StateSpace

    A, B, _ = state_matrices(model, wind_speed, state)
    n = A.shape[0]
    inputs = ["wind"] if model.wind_names == ("u",) else [f"wind_{c}" for c in model.wind_names]
    return control.ss(A, B, np.eye(n), np.zeros((n, len(inputs))), inputs=inputs,
                      outputs=list(model.state_names), states=list(model.state_names),
                      name=f"{model.damper_name}@{wind_speed:g}m/s")


def coupled_states(A: np.ndarray, protect: tuple[int, ...] | list[int] = ()) -> np.ndarray:
    """Indices of the states that feed back into the rest of the system.

    A state whose column of A is zero outside its own row (e.g. the free rotor angle of
    RMD, then its rate) only integrates; its eigenvalue A_ii says nothing of flutter and
    would pin max Re λ at 0. Such states are removed repeatedly, except those in
    ``protect`` (e.g. measured states, which a feedback gain couples), and except where
    A_ii > 0: the removed state's eigenvalue is exactly A_ii (the matrix is block
    triangular), so a lone state that grows on its own (a rotor rate with negative
    damping) is an instability of the system, and is kept for the analyses to see.
    """
    keep = list(range(A.shape[0]))
    if len(keep) == 1:  # a single state has no others to feed back into
        return np.array(keep, dtype=int)
    # round-off zeros count as zeros (sin π ≈ 1e-16 at ERA's γ = π vertex)
    tiny = 1e-12 * float(np.max(np.abs(A), initial=0.0))
    changed = True
    while changed:
        changed = False
        for i in [j for j in keep if j not in protect]:
            others = [j for j in keep if j != i]
            if A[i, i] <= tiny and np.all(np.abs(A[others, i]) <= tiny):
                keep.remove(i)
                changed = True
    if not keep:  # every coupling is below round-off of the largest entry
        raise InputError(
            f"the state matrix spans more than 12 decades (largest entry "
            f"{np.max(np.abs(A)):.3g}): a gain, mass, stiffness or damping of the description "
            "is out of scale, and its eigenvalues cannot be computed in double precision")
    return np.array(keep, dtype=int)


CONSERVED_TOLERANCE = 1e-10
"""Relative size below which a singular value of the stacked, normalised state matrices
counts as zero in :func:`conserved_reduction`. A structural zero is round-off (1e-17 to
1e-16 of the largest entry on the ERA's free arms); a genuine coupling of a mode is many
decades larger (the ERA's weakest, the compensation torque's reaction on the deck, is 1e-3
of the largest entry at γ = 0.5 rad)."""


@dataclass(frozen=True)
class ConservedReduction:
    """The system left once its speed-independent structural zero roots are removed.

    A coordinate on which no force acts (a free ERA arm without controller: gravity
    compensated, no stiffness, no damping) keeps its momentum, y₀ᵀx = const with
    y₀ᵀA(v) = 0 at every speed, and that momentum's integral, y₁ᵀA(v) = y₀ᵀ: rows spanning a
    left-invariant subspace on which A acts nilpotently. A combination of coordinates that
    enters no equation (a cyclic one: A(v) x₀ = 0 at every speed) and its rate span a
    right-invariant one. Each carries exactly as many zero roots, structural and neutral
    (a family of equilibria: the arms rest at any angle), which round-off puts at ±1e-9
    1/s, read as growth. The right ones are divided out (the quotient z = x_k − R x_r, with
    R = X_k X_r⁻¹) and A restricted to Yx = 0 for the left ones (x_r = L x_k there); both
    leave the other eigenvalues of A unchanged, and ``apply(A) = P A Q``. A real root
    crossing zero at one speed (static divergence) is none of these: its null vectors
    vary with v, so it is never removed.

    Attributes
    ----------
    keep, removed : numpy.ndarray
        Indices (into the matrices given) of the states kept and eliminated; the reduced
        system's states are the kept ones (shifted along the cyclic directions, which only
        move eliminated states' partners, for the right ones).
    P, Q : numpy.ndarray
        (len(keep), n) and (n, len(keep)): inputs map by P (B → P B), outputs by Q
        (C → C Q).
    left : numpy.ndarray
        (d, n): the left first integrals' rows, as rows over the original states (an input
        B they do not see, left @ B = 0, keeps them first integrals).
    """

    keep: np.ndarray
    removed: np.ndarray
    P: np.ndarray
    Q: np.ndarray
    left: np.ndarray

    def apply(self, A: np.ndarray) -> np.ndarray:
        """The reduced matrix (or stack of matrices, last two axes): P A Q."""
        return self.P @ A @ self.Q


def _chain(matrices: list[np.ndarray], transpose: bool) -> np.ndarray:
    """Orthonormal rows (left, ``transpose``) or columns of the largest subspace on which
    every matrix acts nilpotently into the chain: x with A x ∈ span Xⱼ₋₁ for all A."""
    n = matrices[0].shape[0]
    scaled = [(m.T if transpose else m) / max(float(np.max(np.abs(m))), 1e-300)
              for m in matrices]
    X = np.zeros((n, 0))
    while X.shape[1] < n:
        off = np.eye(n) - X @ X.T  # the component outside the chain so far
        _, sigma, vt = np.linalg.svd(np.vstack([off @ m for m in scaled]))
        null = vt[sigma <= CONSERVED_TOLERANCE * max(float(sigma[0]), 1e-300)].T
        if null.shape[1] <= X.shape[1]:
            break
        X = np.linalg.qr(null)[0]
    return X.T if transpose else X


def _eliminated(basis: np.ndarray, prefer: list[int]) -> np.ndarray:
    """The states (columns of the d × n ``basis``) to eliminate: ``prefer`` first, each
    taken if it keeps the chosen columns well conditioned."""
    d, n = basis.shape
    chosen: list[int] = []
    for i in prefer + [j for j in range(n) if j not in prefer]:
        if len(chosen) == d:
            break
        if np.linalg.svd(basis[:, chosen + [i]], compute_uv=False)[-1] > 1e-6:
            chosen.append(i)
    return np.array(sorted(chosen), dtype=int)


def conserved_reduction(matrices: list[np.ndarray], prefer: tuple[int, ...] = ()
                        ) -> ConservedReduction:
    """The speed-independent structural zero roots of A(v) and their states' elimination.

    Parameters
    ----------
    matrices : list of array
        A(v) at three or more distinct speeds (with A affine or quadratic in v, what is
        null at three speeds is null at every speed).
    prefer : tuple of int
        States to eliminate first (a damper's free coordinates and rates), so that the
        deck's states stay named in the result.

    The chains are found from the singular values of the normalised matrices side by side
    (:data:`CONSERVED_TOLERANCE`): first the cyclic (right) one, then the first integrals
    (left) of the quotient. They are found on the matrices balanced by one diagonal
    similarity (LAPACK's, powers of 2, exact): a span's lag rows can be 10⁷ times its
    structural ones, and relative to those its stiffness alone looked like round-off, so
    that every modal coordinate was taken for a free one. The reduced system's states
    are the original ones, not their scaled versions.
    """
    scale = balancing(sum(np.abs(m) for m in matrices))
    cut = _conserved_reduction([m / scale[:, None] * scale[None, :] for m in matrices], prefer)
    kept = scale[cut.keep]
    # D_k P D⁻¹ A D Q D_k⁻¹: similar to the balanced reduction, over the states as named
    return ConservedReduction(cut.keep, cut.removed, kept[:, None] * cut.P / scale[None, :],
                              scale[:, None] * cut.Q / kept[None, :], cut.left / scale[None, :])


def balancing(matrix: np.ndarray, sweeps: int = 100) -> np.ndarray:
    """Powers of 2, d, such that D⁻¹ M D (D = diag d) has each state's row and column, off
    the diagonal, of about equal 1-norm: Parlett and Reinsch's balancing, LAPACK's gebal
    without its permutations (scipy.linalg.matrix_balance, which costs 0.3 s to import).
    The similarity is exact in floating point and keeps the eigenvalues.

    Examples
    --------
    A coupling of 1e6 one way and 1e-6 the other is balanced by a ratio of 1e6 ≈ 2²⁰:

    >>> d = balancing(np.array([[0.0, 1e6], [1e-6, 0.0]]))
    >>> bool(d[0] / d[1] == 2.0**20)
    True
    """
    m = np.abs(np.asarray(matrix, dtype=float))
    np.fill_diagonal(m, 0.0)
    d = np.ones(m.shape[0])
    if not np.all(np.isfinite(m)):  # nothing to balance: the caller's own checks refuse it
        return d
    for _ in range(sweeps):  # a few sweeps converge (LAPACK loops likewise)
        changed = False
        for i in range(d.size):
            column, row = m[:, i] @ (d[i] / d), m[i] @ (d / d[i])
            if column == 0.0 or row == 0.0:  # nothing to balance against
                continue
            f = 2.0 ** round(0.5 * math.log2(row / column))
            if f != 1.0 and column * f + row / f < 0.95 * (column + row):
                d[i] *= f
                changed = True
        if not changed:
            break
    return d


def _conserved_reduction(matrices: list[np.ndarray], prefer: tuple[int, ...]
                         ) -> ConservedReduction:
    """:func:`conserved_reduction` of balanced ``matrices``."""
    n = matrices[0].shape[0]
    eye = np.eye(n)
    # the cyclic directions: z = x_k − R x_r
    X = _chain(matrices, transpose=False)
    removed_right = _eliminated(X.T, list(prefer)) if X.shape[1] else np.zeros(0, dtype=int)
    k1 = np.setdiff1d(np.arange(n), removed_right)
    R = X[k1] @ np.linalg.inv(X[removed_right]) if removed_right.size else \
        np.zeros((k1.size, 0))
    P1 = eye[k1] - R @ eye[removed_right]
    Q1 = eye[:, k1]
    reduced = [P1 @ m @ Q1 for m in matrices]
    # the first integrals of the quotient: x_r = L x_k on Y x = 0
    Y = _chain(reduced, transpose=True)
    prefer_k1 = [int(np.flatnonzero(k1 == i)[0]) for i in prefer if i in k1]
    removed_left = _eliminated(Y, prefer_k1) if Y.shape[0] else np.zeros(0, dtype=int)
    k2 = np.setdiff1d(np.arange(k1.size), removed_left)
    eye1 = np.eye(k1.size)
    L = -np.linalg.solve(Y[:, removed_left], Y[:, k2]) if removed_left.size else \
        np.zeros((0, k2.size))
    P = eye1[k2] @ P1
    Q = Q1 @ (eye1[:, k2] + eye1[:, removed_left] @ L)
    removed = np.sort(np.concatenate([removed_right, k1[removed_left]])).astype(int)
    return ConservedReduction(k1[k2], removed, P, Q, Y @ P1)


def free_states(model: BridgeModel, keep: np.ndarray, matrices: list[np.ndarray]
                ) -> tuple[np.ndarray, ConservedReduction]:
    """:func:`conserved_reduction` of ``matrices`` (A at three or more speeds, over the
    states ``keep``), preferring the damper's coordinates and rates; returns the new
    ``keep`` (indices of the model's states) and the reduction."""
    names = [model.state_names[i] if i < len(model.state_names) else "lag" for i in keep]
    deck = set(model.coordinate_names[:2]) if model.modal is None else \
        {f"q_{m}" for m in model.modal.modes}
    damper = [c for c in model.coordinate_names if c not in deck]
    prefer = tuple(j for j, name in enumerate(names)
                   if name in damper or name.removesuffix("_dot") in damper)
    reduction = conserved_reduction(matrices, prefer)
    return keep[reduction.keep], reduction


def free_coordinates(model: BridgeModel, keep: np.ndarray) -> list[str]:
    """The model's coordinates none of whose states is analysed (free: neutral)."""
    names = {model.state_names[i] for i in keep}
    return [c for c in model.coordinate_names if c not in names and f"{c}_dot" not in names]


@dataclass(frozen=True, eq=False)
class FlutterResult:
    """Outcome of a flutter analysis.

    Attributes
    ----------
    v_crit : float or None
        Critical wind speed [m/s]: the lowest speed at which the section loses stability,
        by flutter or by static divergence (see ``kind``); ``None`` when it stays stable
        over the searched range.
    frequency_hz : float or None
        Frequency of the mode that goes unstable, at v_crit [Hz] (0 for divergence).
    mode_shape : dict or None
        Its shape as complex amplitudes of ``h/b`` and ``alpha`` (α normalised to 1).
    speeds : numpy.ndarray
        The sweep [m/s].
    eigenvalues : numpy.ndarray
        (n_speeds, n_modes): the structural modes tracked along the sweep, one column per
        mode in the order of ``labels`` [1/s].
    method : str
    v_range : tuple
    kind : str or None
        ``"flutter"`` (an oscillating mode crosses Re p = 0) or ``"divergence"`` (a real
        root crosses zero: static divergence), whichever comes first.
    v_flutter, v_divergence : float or None
        The two speeds apart, each ``None`` when not found in the range [m/s].
    labels : tuple of str
        Each mode by its dominant degree of freedom where the tracking starts: at the
        lowest speed (state space) or in still air (p-k) ("heave 1", …).
    critical_mode : str or None
        The label of the mode that goes unstable at v_crit.
    uncertain : bool
        The sign change that gave v_crit is not a clean crossing (noisy data): the speed
        is a best estimate, explained in ``warnings``.
    warnings : tuple of str
        One line each, for the user (the CLI prints them on stderr).
    """

    v_crit: float | None
    frequency_hz: float | None
    mode_shape: dict | None
    speeds: np.ndarray
    eigenvalues: np.ndarray
    method: str
    v_range: tuple[float, float]
    damper: str = "none"
    details: dict = field(default_factory=dict)
    kind: str | None = None
    v_flutter: float | None = None
    v_divergence: float | None = None
    labels: tuple[str, ...] = ()
    critical_mode: str | None = None
    uncertain: bool = False
    warnings: tuple[str, ...] = ()

    @property
    def frequencies_hz(self) -> np.ndarray:
        """|Im λ| / 2π of every tracked mode along the sweep [Hz]."""
        return np.abs(self.eigenvalues.imag) / (2 * math.pi)

    @property
    def damping_ratios(self) -> np.ndarray:
        """−Re λ / |λ| of every tracked mode along the sweep."""
        magnitude = np.abs(self.eigenvalues)
        return np.where(magnitude > 0, -self.eigenvalues.real / np.maximum(magnitude, 1e-300),
                        0.0)

    def oscillatory_modes(self) -> np.ndarray:
        """Columns of the modes with positive frequency (one of each conjugate pair)."""
        imag = self.eigenvalues.imag
        return np.flatnonzero(np.median(imag, axis=0) > 1e-6)

    def mode(self, label: str) -> np.ndarray:
        """The eigenvalues of the mode called ``label`` along the sweep [1/s]."""
        return self.eigenvalues[:, list(self.labels).index(label)]

    @property
    def unstable_at_lowest_speed(self) -> bool:
        """Already unstable at the lowest speed searched: v_crit lies below the range."""
        return bool(self.details.get("unstable_at_lowest_speed", False))

    @property
    def message(self) -> str:
        lo, hi = self.v_range
        if self.unstable_at_lowest_speed:
            reason = self.details.get("lowest_speed_reason") or (
                "the critical speed is below it; lower the start of the speed range")
            return f"already unstable at {lo:g} m/s, the lowest speed searched: {reason} " \
                   f"({self.method})"
        if self.v_crit is None:
            return f"no flutter between {lo:g} and {hi:g} m/s, and no static divergence " \
                   f"({self.method})"
        mode = f", {self.critical_mode}" if self.critical_mode else ""
        if self.kind == "divergence":
            text = (f"static divergence at v_D = {self.v_crit:.2f} m/s{mode} (a real root "
                    "crosses zero, no oscillation)")
            if self.v_flutter is not None:
                text += f"; flutter would follow at {self.v_flutter:.2f} m/s"
        else:
            text = f"flutter at v_crit = {self.v_crit:.2f} m/s, f = {self.frequency_hz:.4f} Hz" \
                   f"{mode}"
            if self.v_divergence is not None:
                text += f"; static divergence at {self.v_divergence:.2f} m/s"
        if self.uncertain:
            text += " [uncertain: noisy sign change]"
        return f"{text} ({self.method})"

    def summary(self) -> dict:
        """The figures ``ersa flutter --json`` prints."""
        shape = None if self.mode_shape is None else {
            key: {"abs": abs(value), "phase_deg": math.degrees(np.angle(value))}
            for key, value in self.mode_shape.items()}
        modes = self.oscillatory_modes()
        frequency, damping = self.frequencies_hz, self.damping_ratios
        return {"v_crit": self.v_crit, "frequency_hz": self.frequency_hz, "method": self.method,
                "kind": self.kind, "v_flutter": self.v_flutter,
                "v_divergence": self.v_divergence, "critical_mode": self.critical_mode,
                "uncertain": self.uncertain, "warnings": list(self.warnings),
                "damper": self.damper, "v_range": list(self.v_range), "mode_shape": shape,
                "message": self.message,
                "modes": [{"label": label, "frequency_hz": frequency[:, j].tolist(),
                           "damping_ratio": damping[:, j].tolist()}
                          for j, label in enumerate(self.labels)],
                "sweep": {"v": self.speeds.tolist(),
                          "frequency_hz": frequency[:, modes].T.tolist(),
                          "damping_ratio": damping[:, modes].T.tolist()},
                **self.details}


def structural_labels(model: BridgeModel, x0: np.ndarray, keep: np.ndarray,
                      vectors: np.ndarray, frequencies: np.ndarray,
                      left: np.ndarray | None = None) -> list[str]:
    """Labels of the modes whose state-space eigenvectors (over the states ``keep``) are
    the columns of ``vectors``, by the kinetic energy share of each coordinate; with their
    left eigenvectors (rows of ``left``) a root mostly of lag states is an aerodynamic lag
    root (:func:`~ersa.flutter.modes.lag_participation`)."""
    names = [model.state_names[i] for i in keep]
    lags = [i for i, n in enumerate(names) if n.startswith("ae") and n[2:].isdigit()]
    lag_share = lag_participation(left, vectors, lags) if left is not None and lags else None
    coordinates = [c for c in model.coordinate_names if c in names]
    rates = [model.index(f"{c}_dot") for c in coordinates]
    mass = mass_matrix(model.energy, x0, rates)
    rows = [names.index(c) for c in coordinates]
    if model.modal is not None:  # a span model: a mode is labelled by its dominant mode
        shares = np.real(np.conj(vectors[rows]) * (mass @ vectors[rows]))
        dominant = [coordinates[int(np.argmax(shares[:, j]))] for j in range(shares.shape[1])]
        labels = [c[2:] if c.startswith("q_") else c for c in dominant]
        return [f"{label} ({j + 1})" if labels.count(label) > 1 else label
                for j, label in enumerate(labels)]
    return mode_labels(vectors[rows], frequencies, coordinates, mass, lag_share)


def static_label(model: BridgeModel, keep: np.ndarray, matrix: np.ndarray,
                 structural: np.ndarray) -> str:
    """The label of a diverging real root ("torsion 1", …): the coordinate whose static
    equation loses its stiffness, numbered as the first mode of that coordinate, the
    same in both methods (not the oscillating mode that happens to lie nearest zero).

    At rest (rates and lag states zero) q̈ = G q, G the rate rows and coordinate columns
    of ``matrix`` (over the states ``keep``). With v and y its right and left null
    vectors, coordinate i takes part by |y_i (G₀ v)_i| (G₀ the same block of
    ``structural``, the structure without wind: −M⁻¹K_s), dimensionless. The static shape
    alone would not do: the lift a twist makes bends a soft heave spring far, and a
    torsional divergence would be called heave.
    """
    names = [model.state_names[i] for i in keep]
    coordinates = [c for c in model.coordinate_names if c in names and f"{c}_dot" in names]
    rows = [names.index(f"{c}_dot") for c in coordinates]
    cols = [names.index(c) for c in coordinates]
    G, G0 = matrix[np.ix_(rows, cols)], structural[np.ix_(rows, cols)]
    values, right = np.linalg.eig(G)
    values_t, left = np.linalg.eig(G.T)
    v = right[:, int(np.argmin(np.abs(values)))]
    y = left[:, int(np.argmin(np.abs(values_t)))]
    name = coordinates[int(np.argmax(np.abs(y * (G0 @ v))))]
    if model.modal is not None and name.startswith("q_"):  # a span model: the mode's name
        return name[2:]
    return f"{base_name(name)} 1"


def analyse_sweep(method: str, speeds: np.ndarray, tracked: np.ndarray, labels: list[str],
                  flutter_values: np.ndarray, flutter_at: Callable[[float, int], float],
                  det_values: np.ndarray, det_at: Callable[[float, int], float], tol: float,
                  critical_at: Callable[[float, int, str],
                                        tuple[complex, dict | None, str | None]],
                  damper: str, details: dict, warnings: list[str]) -> FlutterResult:
    """The critical speeds of a sweep, shared by both methods.

    ``flutter_values`` is max Re p over the oscillating modes at each speed,
    ``det_values`` the determinant of the system at zero frequency (its sign flips when a
    real root crosses zero); ``flutter_at``/``det_at`` re-evaluate them inside a bracket
    continuing from the sweep index given. ``critical_at(v, i, kind)`` returns the
    critical eigenvalue, the mode shape there and the mode's label if it has its own (a
    diverging real root is none of the tracked oscillating modes), else ``None``: the
    tracked mode nearest the eigenvalue.
    """
    lo, hi = float(speeds[0]), float(speeds[-1])
    unstable = bool(flutter_values[0] > 0 or details.pop("_real_unstable_at_lowest", False))
    details["unstable_at_lowest_speed"] = unstable
    flutter = divergence = None
    if not unstable:
        flutter = first_crossing(flutter_values, speeds, flutter_at, tol)
        divergence = first_crossing(det_values, speeds, det_at, tol, sign_change=True)
    first = min((c for c in (flutter, divergence) if c is not None), key=lambda c: c.v,
                default=None)
    if first is None:
        return FlutterResult(None, None, None, speeds, tracked, method, (lo, hi), damper,
                             details, labels=tuple(labels), warnings=tuple(warnings))
    kind = "divergence" if first is divergence else "flutter"
    value, shape, label = critical_at(first.v, first.index, kind)
    frequency = 0.0 if kind == "divergence" else abs(value.imag) / (2 * math.pi)
    if label is None and labels:
        label = labels[int(np.argmin(np.abs(tracked[first.index] - value)))]
    if first.uncertain:
        warnings.append(f"{kind} speed {first.v:.2f} m/s is uncertain: {first.message}")
    return FlutterResult(first.v, frequency, shape, speeds, tracked, method, (lo, hi), damper,
                         details, kind, None if flutter is None else flutter.v,
                         None if divergence is None else divergence.v, tuple(labels),
                         label, first.uncertain, tuple(warnings))

MAX_SWEEP_POINTS = 20_000
"""Most wind speeds of one sweep (the default sweep has 199)."""


def sweep_speeds(v_range: tuple[float, float], v_step: float) -> np.ndarray:
    """The sweep's wind speeds [m/s], checked (at most :data:`MAX_SWEEP_POINTS`)."""
    lo, hi = map(float, v_range)
    if not (0 < lo < hi and math.isfinite(hi)):
        raise InputError(f"the speed range must satisfy 0 < LO < HI, got {lo:g} {hi:g}",
                         "v_range")
    if not (v_step > 0 and math.isfinite(v_step)):
        raise InputError(f"the speed step must be positive, got {v_step:g}", "v_step")
    if v_step > hi - lo:  # else the sweep would be LO alone
        raise InputError(f"the speed step {v_step:g} m/s exceeds the range {lo:g} to {hi:g} "
                         "m/s", "v_step")
    points = (hi - lo) / v_step
    if points > MAX_SWEEP_POINTS:
        raise InputError(f"the sweep from {lo:g} to {hi:g} m/s in steps of {v_step:g} m/s has "
                         f"{points:.3g} points; the limit is {MAX_SWEEP_POINTS}",
                         ("v_range", "v_step"))
    speeds = np.arange(lo, hi + 0.5 * v_step, v_step)
    return speeds[speeds <= hi]


def critical_speed(model: BridgeModel, v_range: tuple[float, float] = (1.0, 100.0),
                   v_step: float = 0.5, state: np.ndarray | None = None,
                   tol: float = 0.01) -> FlutterResult:
    """Critical wind speed of the linearised model by its eigenvalues.

    Flutter is the first speed at which an oscillating eigenvalue crosses Re λ = 0; static
    divergence the first at which a real one crosses zero (det A changes sign). Both are
    bracketed on the sweep and refined on the sweep's own end values, so a crossing can
    never be lost between the sweep and the refinement.

    Parameters
    ----------
    model : BridgeModel
    v_range : (float, float)
        Searched wind speeds [m/s]; the lower end should be above 0, where the lag
        states have zero decay.
    v_step : float
        Sweep step [m/s]; the crossing is then refined to ``tol``.
    state : array, optional
        Point of linearisation (:func:`operating_point`); the zero state by default.
    tol : float
        Tolerance of v_crit [m/s].

    Examples
    --------
    >>> import ersa
    >>> from ersa.flutter import critical_speed
    >>> model = ersa.build_model(ersa.load_config(ersa.example_path()), None)
    >>> result = critical_speed(model)
    >>> round(result.v_crit, 1), result.kind, result.critical_mode, result.labels
    (39.1, 'flutter', 'torsion 1', ('heave 1', 'torsion 1'))
    """
    speeds = sweep_speeds(v_range, v_step)
    lo, hi = map(float, v_range)
    x0 = operating_point(model) if state is None else np.asarray(state, dtype=float)
    if not np.all(np.isfinite(x0)):
        raise InputError("the point of linearisation must be finite")
    polynomial = _speed_polynomial(model, x0, hi)
    if polynomial is not None:  # A(v) = c0 + v c1 + v² c2 over every state
        c0, c1, c2 = polynomial
        v_mid = 0.5 * (lo + hi)
        keep = coupled_states(c0 + v_mid * c1 + v_mid**2 * c2)
        c0, c1, c2 = (c[np.ix_(keep, keep)] for c in polynomial)
        keep, reduction = free_states(model, keep, [c0 + v * c1 + v**2 * c2
                                                    for v in (lo, v_mid, hi)])
        c0, c1, c2 = (reduction.apply(c) for c in (c0, c1, c2))

        def matrix(v: float) -> np.ndarray:
            return c0 + v * c1 + v**2 * c2

        # every speed's A(v) as one matrix product: (1, v, v²) times the three coefficients
        powers = np.stack([np.ones_like(speeds), speeds, speeds**2], axis=1)
        stack = (powers @ np.stack([c0, c1, c2]).reshape(3, -1)).reshape(
            speeds.size, keep.size, keep.size)
    else:
        coupled = coupled_states(state_matrices(model, 0.5 * (lo + hi), x0)[0])

        def coupled_matrix(v: float) -> np.ndarray:
            return state_matrices(model, v, x0)[0][np.ix_(coupled, coupled)]

        keep, reduction = free_states(model, coupled, [coupled_matrix(v)
                                                       for v in (lo, 0.5 * (lo + hi), hi)])

        def matrix(v: float) -> np.ndarray:
            return reduction.apply(coupled_matrix(v))

        stack = np.array([matrix(v) for v in speeds])
    with _blas_threads(keep.size):  # OpenBLAS's threads cost 5-20x on 146 states
        # the eigenvalues of every speed in one batch; eigenvectors only where the tracker
        # needs them (the start's labels, and speeds where the eigenvalues alone are ambiguous)
        sets = np.linalg.eigvals(stack)
        values, vectors = np.linalg.eig(stack[0])
        osc = np.flatnonzero(values.imag > 0)
        order = osc[np.argsort(values[osc].imag)]
        try:  # the left eigenvectors, for the lag roots' labels
            left = np.linalg.inv(vectors)[order]
        except np.linalg.LinAlgError:  # a defective matrix: labels by the structure alone
            left = None
        labels = structural_labels(model, x0, keep, vectors[:, order], values[order].imag,
                                   left) if order.size else []
        tracked, encounters = track_sweep(speeds, lambda v: np.linalg.eig(matrix(v)),
                                          Modes(values[order], vectors[:, order]), values=sets)
        # max Re λ over the oscillating roots (oscillatory_growth) and det A, every speed at once
        flutter_values = np.max(np.where(sets.imag > 0, sets.real, -np.inf), axis=1)
        det_values = np.prod(sets, axis=1).real
        details: dict = {"states": [model.state_names[i] for i in keep],
                         "free_coordinates": free_coordinates(model, keep),
                         "_real_unstable_at_lowest": bool(np.max(sets[0].real) > 0)}
        if flutter_values[0] > 0 or details["_real_unstable_at_lowest"]:
            details["lowest_speed_reason"] = _lowest_speed_reason(model, x0, keep, sets[0],
                                                                  tracked[0], labels)

        def critical_at(v: float, i: int, kind: str) -> tuple[complex, dict | None, str | None]:
            values, vectors = np.linalg.eig(matrix(v))
            if kind == "divergence":
                j = int(np.argmin(np.abs(values)))  # the root through zero
                label = static_label(model, keep, matrix(v), matrix(speeds[0]))
            else:
                j = int(np.argmax(np.where(values.imag > 0, values.real, -np.inf)))
                label = None
            if model.modal is not None:  # a span model: the modes taking part
                from ersa.flutter.multimode import mode_participation, participating

                shares = mode_participation(model, details["states"], vectors[:, j])[1]
                details.update(mode_shares=shares, flutter_modes=participating(shares))
            return complex(values[j]), _mode_shape(model, keep, vectors[:, j]), label

        result = analyse_sweep(
            "statespace", speeds, tracked, labels, flutter_values,
            lambda v, i: oscillatory_growth(np.linalg.eigvals(matrix(v))),
            det_values, lambda v, i: float(np.prod(np.linalg.eigvals(matrix(v))).real), tol,
            critical_at, model.damper_name, details, [])
        together = encounters.warnings(labels, "state-space", result)
        return dataclasses.replace(result, warnings=result.warnings + together) if together \
            else result


ONE_BLAS_THREAD_FROM = 100
"""From this many states the sweep runs BLAS on one thread (:func:`_blas_threads`)."""


def _blas_threads(states: int) -> contextlib.AbstractContextManager:
    """One BLAS thread for the sweep's eigenproblems from :data:`ONE_BLAS_THREAD_FROM`
    states (``ersa.numerics.single_threaded_blas``), else the process's setting.

    Measured on 2 shared cores (``bench.mode_growth``): OpenBLAS on 2 threads took the
    stacked eigenvalues of a 48-mode span (146 states) 3–15 s of CPU against 0.63–0.65 s
    on one, and those of a 24-mode span (74 states) 0.118–0.145 s against 0.117–0.121 s,
    no gain (the sweep's CPU time at 74 states rose by 10–20 % with the limit, when it
    still cost a 4 ms scan per call), so smaller models keep the process's setting and
    do not load scipy.linalg for it."""
    if states < ONE_BLAS_THREAD_FROM:
        return contextlib.nullcontext()
    from ersa.numerics import single_threaded_blas

    return single_threaded_blas()


def _speed_polynomial(model: BridgeModel, x0: np.ndarray, v_max: float
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """(c0, c1, c2) of A(v) = c0 + v c1 + v² c2 over all states when the model's Jacobian is
    quadratic in the wind speed, as the RFA's terms v² A0, v b A1, v² D and −(v/b) R make
    it; fitted at 0 and ±v_max (so that round-off is not amplified by v_max²) and checked
    at a fourth speed, None (evaluate the model at every speed) if it is not."""
    v_max = max(abs(float(v_max)), 1.0)
    key = (x0.tobytes(), v_max)
    known = _POLYNOMIALS.setdefault(model, {})
    if key not in known:  # four Jacobian evaluations: 0.1 s for a 48-mode span
        known[key] = _fitted_polynomial(model, x0, v_max)
    return known[key]


_POLYNOMIALS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
"""The fitted A(v) of each model by point of linearisation and v_max, built once (a model
is frozen: its Jacobians, hence the fit, never change)."""


def _fitted_polynomial(model: BridgeModel, x0: np.ndarray, v_max: float
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """The fit and check of :func:`_speed_polynomial`."""
    A = [state_matrices(model, v, x0)[0] for v in (0.0, v_max, -v_max)]
    c0 = A[0]
    c1 = 0.5 * (A[1] - A[2]) / v_max
    c2 = (0.5 * (A[1] + A[2]) - A[0]) / v_max**2
    v_check = 0.37 * v_max
    check = state_matrices(model, v_check, x0)[0]
    scale = max(float(np.max(np.abs(check))), float(np.max(np.abs(A[1]))), 1e-300)
    if not np.allclose(c0 + v_check * c1 + v_check**2 * c2, check, rtol=0,
                       atol=1e-10 * scale):
        return None
    return c0, c1, c2


def _lowest_speed_reason(model: BridgeModel, x0: np.ndarray, keep: np.ndarray,
                         values: np.ndarray, modes: np.ndarray, labels: list[str]) -> str:
    """Why the linearised model is unstable at the lowest speed, in the user's terms."""
    # ∂q̈/∂f = M_tot⁻¹ on (h, α): the Schur complement of the damper block is positive
    # definite exactly when the whole aeroelastic mass matrix is (docs/theory.md)
    deck = ("h", "alpha") if model.modal is None else \
        tuple(f"q_{m}" for m in model.modal.modes)
    inverse = forced(model, 1.0, x0)[1][[model.index(f"{c}_dot") for c in deck]]
    symmetric = 0.5 * (inverse + inverse.T)
    if not np.all(np.isfinite(symmetric)) or np.min(np.linalg.eigvalsh(symmetric)) <= 0:
        return ("the aeroelastic mass matrix (structure plus the RFA's A2 added mass) is not "
                "positive definite: the fit's mass term cancels the deck's mass; refit with "
                "a bounded mass term or none (fit-rfa --no-mass-term)")
    if labels and np.max(modes.real) > 0:
        j = int(np.argmax(modes.real))
        hint = " (or the controller destabilises the structure)" if model.damper else ""
        return (f"mode {labels[j]} grows at {modes[j].real:+.3g} 1/s; the critical speed is "
                f"below the range: lower the start of the speed range{hint}")
    j = int(np.argmax(values.real))
    return (f"a non-oscillating root grows at {values[j].real:+.3g} 1/s (statically unstable "
            "at the lowest speed)")


def _mode_shape(model: BridgeModel, keep: np.ndarray, vector: np.ndarray) -> dict:
    names = [model.state_names[i] for i in keep]
    if model.modal is not None:  # a span model: amplitudes of the modal coordinates
        from ersa.flutter.multimode import mode_participation

        return mode_participation(model, names, vector)[0]
    b = model.section.half_width
    h, alpha = vector[names.index("h")], vector[names.index("alpha")]
    if abs(alpha) == 0:
        return {"h/b": complex(1.0), "alpha": complex(0.0)}
    return {"h/b": complex(h / b / alpha), "alpha": complex(1.0)}
