"""Flutter with uncertain derivatives: Monte Carlo, sensitivities and the worst case.

Measured flutter derivatives scatter by 5–20 % between tests. This module propagates that
scatter to the linear critical speed (docs/robustness.md):

* **Perturbation.** Each of Scanlan's H1*–H4*, A1*–A4* is changed by a smooth random
  function of the reduced velocity V* = U/(fB), δX_j(V*) = σ_j(V*) Σ_m ξ_jm φ_m(x), with x
  the data's V* range mapped to [0, 1], φ a constant and ``(functions − 1) / 2`` cosine and
  sine pairs, all weighted 1/√(pairs + 1) so that Σ_m φ_m² = 1: with ξ ~ N(0, 1) the
  pointwise standard deviation is exactly σ_j(V*). σ_j is a relative scatter times |X_j|
  (``scatter``), or the standard deviation of repeated measurements in the CSV
  (``from_data``). ξ is truncated at ±``truncation``, which is also the box of the worst
  case, so that every sample lies inside the box searched.
* **Linear operator.** For fixed lags R and fixed E the RFA of Eq. (18) is linear in
  A0, A1, A2 and D, so a perturbation of the derivatives maps to the RFA by one weighted
  least-squares operator, built once (:func:`rfa_operator`); the nominal RFA plus the
  operator's image is each sample's RFA.
* **Critical speed.** The closed-loop state matrix A(v, θ) is derived once by CasADi with
  the RFA matrices θ = (A0, A1, A2, D, E) as symbolic parameters (A2 enters through the
  mass matrix) and swept with numpy's eigenvalues; the crossing is refined by
  :func:`ersa.numerics.find_root`. ``method="pk"`` runs p-k on the perturbed derivatives
  instead (slower, no RFA).
* **Sensitivities** ∂v_crit/∂ε_j of a uniform relative change X_j → (1 + ε_j) X_j, by the
  implicit function theorem on the critical eigenvalue, ∂v/∂θ = −Re(∂λ/∂θ) / Re(∂λ/∂v),
  with ∂λ/∂p = wᴴ (∂A/∂p) u / (wᴴ u) (left and right eigenvectors w, u; ∂A from CasADi).
* **Worst case** over the box |ξ| ≤ ``truncation`` by L-BFGS-B from the corner that the
  sensitivities point to, restarted from any sample that lies lower.

Samples run through any :class:`concurrent.futures.Executor` (a process pool of
``workers``, or a Dask client's executor); every perturbation is drawn up front from
``numpy.random.default_rng(seed)``, so the result does not depend on the workers.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from concurrent.futures import Executor
from dataclasses import dataclass, field, replace

import casadi as ca
import numpy as np

from ersa.config import Config, DerivativeAero
from ersa.errors import ConfigError, ErsaError, InputError
from ersa.flutter.aeromodel import build_model, with_aero_model
from ersa.flutter.modes import first_crossing
from ersa.flutter.statespace import (
    ConservedReduction,
    coupled_states,
    free_states,
    operating_point,
    sweep_speeds,
)
from ersa.models.aero import aeroelastic_terms
from ersa.models.aerodata import aero_derivatives, config_rfa
from ersa.models.damper import Damper
from ersa.models.linear import jacobians
from ersa.rfa.approximation import RationalFunctionApproximation
from ersa.rfa.derivatives import FlutterDerivatives
from ersa.rfa.notation import SCANLAN_MAP
from ersa.workers import check_workers, process_pool, stop_pool

__all__ = ["DERIVATIVES", "METHODS", "PerturbedAero", "RobustnessProblem",
           "RobustnessRequirements", "RobustnessResult",
           "RobustnessSettings", "draw_coefficients", "perturbation_basis", "prepare",
           "rfa_operator", "robust_models", "run_samples", "standard_deviation",
           "robustness"]

DERIVATIVES = ("H1", "H2", "H3", "H4", "A1", "A2", "A3", "A4")
"""The in-plane Scanlan derivatives perturbed, in this order."""
METHODS = ("statespace", "pk")
MAX_SAMPLES = 100_000
"""Most Monte Carlo samples (each is a critical-speed search: about 10⁵ take an hour)."""
MAX_TRUNCATION = 8.0
"""Largest truncation of the normal coefficients ξ (in standard deviations)."""
MAX_SCATTER = 10.0
"""Largest relative scatter of a derivative (1000 %: the sign of every derivative already
flips in most samples)."""
MAX_FUNCTIONS = 101
"""Most random functions per derivative (the sensitivities and the worst-case search take
8 × functions parameters)."""
BELOW_RANGE = math.nan
"""The critical speed of a sample already unstable at the lowest searched speed: it lies
below the range and has no value; such samples are counted apart
(:attr:`RobustnessResult.below_range`), kept out of the quantiles and warned about."""

_BLOCK = 16  # speeds per block of the sweep

# Scanlan derivative -> (element (m, n), its factor, real (0) or imaginary (1) part of c_mn)
_PLACE = {name: (element, factor, part) for element, (factor, re, im) in SCANLAN_MAP.items()
          for part, name in enumerate((re, im))}


@dataclass(frozen=True)
class RobustnessSettings:
    """Options of a robustness study; the one source of the command's defaults.

    Parameters
    ----------
    scatter : float or mapping of str to float
        Relative standard deviation of the derivatives (0.1: 10 %), one for all of
        H1*–H4*, A1*–A4* or one per name (missing names: 0).
    from_data : bool
        Take the standard deviation from the repeated measurements in the derivative file
        instead (``FlutterDerivatives.scatter``); ``scatter`` is then ignored.
    samples : int
        Monte Carlo samples.
    seed : int
        Seed of ``numpy.random.default_rng``.
    functions : int
        Random smooth functions per derivative: 1 (a constant), 3 (with one cosine and
        sine pair), 5, … (odd).
    truncation : float
        Each coefficient ξ is drawn from N(0, 1) truncated at ±truncation; the worst case
        searches the same box.
    method : {"statespace", "pk"}
        Critical speed of each sample: eigenvalues of the RFA model, or p-k on the
        perturbed derivatives.
    v_range : (float, float)
        Searched wind speeds [m/s].
    v_step : float
        Sweep step [m/s].
    tol : float
        Tolerance of each critical speed [m/s].
    gamma : float, optional
        Arm angle of the linearisation [rad] (ERA: 0 gives K1).
    """

    scatter: float | Mapping[str, float] = 0.1
    from_data: bool = False
    samples: int = 500
    seed: int = 1
    functions: int = 3
    truncation: float = 3.0
    method: str = "statespace"
    v_range: tuple[float, float] = (1.0, 150.0)
    v_step: float = 0.5
    tol: float = 1e-6
    gamma: float | None = None

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise InputError(f"method must be one of {', '.join(METHODS)}, got {self.method!r}")
        if not 1 <= self.samples <= MAX_SAMPLES:
            raise InputError(f"samples must be 1 to {MAX_SAMPLES}, got {self.samples}",
                             "samples")
        if self.functions < 1 or self.functions % 2 == 0 or self.functions > MAX_FUNCTIONS:
            raise InputError(f"functions must be odd (1, 3, 5, …) and at most {MAX_FUNCTIONS}, "
                             f"got {self.functions}", "functions")
        if not (isinstance(self.seed, int | np.integer) and self.seed >= 0):
            raise InputError(f"seed must be a whole number ≥ 0, got {self.seed!r}", "seed")
        if not 0 < self.truncation <= MAX_TRUNCATION:
            raise InputError(f"truncation must be positive and at most {MAX_TRUNCATION:g} "
                             f"(beyond, the normal distribution's tails hold < 1e-15), got "
                             f"{self.truncation}", "truncation")
        if not (self.tol > 0):
            raise InputError(f"tol must be positive, got {self.tol}")
        for name, value in self.relative_scatter().items():
            if not 0 <= value <= MAX_SCATTER:
                raise InputError(f"scatter of {name}* must be 0 to {MAX_SCATTER:g} (relative), "
                                 f"got {value}", "scatter")

    def relative_scatter(self) -> dict[str, float]:
        """The relative scatter of each of :data:`DERIVATIVES`."""
        if isinstance(self.scatter, Mapping):
            unknown = set(self.scatter) - set(DERIVATIVES)
            if unknown:
                raise InputError(f"scatter names unknown derivatives {sorted(unknown)}; "
                                 f"use {', '.join(DERIVATIVES)}")
            return {name: float(self.scatter.get(name, 0.0)) for name in DERIVATIVES}
        return dict.fromkeys(DERIVATIVES, float(self.scatter))


@dataclass(frozen=True)
class RobustnessRequirements:
    """Requirements of ``ersa verify --robust`` on a robustness study.

    Parameters
    ----------
    quantile : float
        The percentile checked [%] (5: the speed that 95 % of the samples exceed).
    v_required : float, optional
        The quantile must reach this speed [m/s] (e.g. the design wind speed with its
        safety factor); not checked when None.
    max_loss : float
        The quantile may lie at most this fraction below the nominal critical speed.
    settings : RobustnessSettings
        The study.
    """

    quantile: float = 5.0
    v_required: float | None = None
    max_loss: float = 0.10
    settings: RobustnessSettings = field(default_factory=RobustnessSettings)

    def __post_init__(self) -> None:
        if not 0 < self.quantile < 100:
            raise InputError(f"the quantile must lie between 0 and 100 %, got {self.quantile}")
        if not 0 <= self.max_loss < 1:
            raise InputError(f"max_loss must lie in [0, 1), got {self.max_loss}", "max_loss")
        if self.v_required is not None and not (self.v_required > 0
                                                and math.isfinite(self.v_required)):
            raise InputError(f"v_required must be a positive, finite speed [m/s], got "
                             f"{self.v_required}", "v_required")


def perturbation_basis(reduced_velocity: np.ndarray, functions: int = 3) -> np.ndarray:
    """The smooth functions φ_m(V*) of the perturbation, shape (n, functions).

    A constant and (functions − 1)/2 pairs cos(jπx), sin(jπx) over x ∈ [0, 1] (the data's
    range of V*), each weighted 1/√(pairs + 1), so that Σ_m φ_m(x)² = 1 at every point.

    Examples
    --------
    >>> phi = perturbation_basis(np.array([2.0, 5.0, 10.0]), 3)
    >>> np.allclose((phi**2).sum(axis=1), 1.0)
    True
    """
    v = np.asarray(reduced_velocity, dtype=float)
    span = float(v.max() - v.min())
    x = (v - v.min()) / span if span > 0 else np.zeros_like(v)
    pairs = (functions - 1) // 2
    columns = [np.ones_like(x)]
    for j in range(1, pairs + 1):
        columns += [np.cos(j * math.pi * x), np.sin(j * math.pi * x)]
    return np.stack(columns, axis=1) / math.sqrt(pairs + 1)


# --------------------------------------------------------------------------- RFA operator
def _theta(rfa: RationalFunctionApproximation) -> np.ndarray:
    """θ = (A0, A1, A2, D, E), each row by row."""
    return np.concatenate([rfa.A0.ravel(), rfa.A1.ravel(), rfa.A2.ravel(), rfa.D.ravel(),
                           rfa.E.ravel()])


def _rfa(theta: np.ndarray, lags: np.ndarray, source: str = "") -> RationalFunctionApproximation:
    N = lags.size
    A0, A1, A2 = (theta[4 * i:4 * i + 4].reshape(2, 2) for i in range(3))
    D = theta[12:12 + 2 * N].reshape(2, N)
    E = theta[12 + 2 * N:12 + 4 * N].reshape(N, 2)
    return RationalFunctionApproximation(A0, A1, A2, D, E, lags, source=source)


def rfa_operator(rfa: RationalFunctionApproximation, reduced_frequency: np.ndarray,
                 scale: np.ndarray | None = None) -> np.ndarray:
    """The least-squares map from a change of Q(k) at the points k to a change of θ.

    For fixed lags R and E, Eq. (18) is linear in A0, A1, A2 and D: row m of Q is
    Q_mn(k) = A0_mn + ik A1_mn + (ik)² A2_mn + Σ_j D_mj ik/(ik + R_j) E_jn. The returned
    matrix L (len θ × 8n) gives Δθ = L [Re ΔQ; Im ΔQ] (ΔQ of shape (n, 2, 2), flattened
    row by row) with ΔE = 0, minimising Σ |w_mn (ΔQ̂ − ΔQ)|², w_mn = 1/max_k |Q_mn| as in
    the fit (:mod:`ersa.rfa.fitting`). A2 stays zero when the nominal RFA has none.

    Parameters
    ----------
    rfa : RationalFunctionApproximation
        The nominal RFA (its lags and E are kept).
    reduced_frequency : array, shape (n,)
        The points k of the data.
    scale : array, shape (2, 2), optional
        max_k |Q_mn| of the nominal data (weights 1/scale); by default of the RFA itself.

    Examples
    --------
    >>> import ersa
    >>> rfa = ersa.load_config(ersa.example_path()).aero
    >>> k = np.geomspace(0.05, 2.0, 30)
    >>> L = rfa_operator(rfa, k)
    >>> dq = 0.01 * rfa.evaluate(k)   # a change the RFA can represent (E fixed)
    >>> dtheta = L @ np.concatenate([dq.real.ravel(), dq.imag.ravel()])
    >>> bool(np.allclose(dtheta[:12], 0.01 * _theta(rfa)[:12]))
    True
    """
    k = np.asarray(reduced_frequency, dtype=float).ravel()
    n, N = k.size, rfa.n_lags
    if scale is None:
        scale = np.abs(rfa.evaluate(k)).max(axis=0)
    scale = np.where(np.asarray(scale) > 0, scale, 1.0)
    ik = 1j * k
    basis = np.stack([np.ones_like(ik), ik, ik**2], axis=1)          # (n, 3)
    lag = ik[:, None] / (ik[:, None] + rfa.lags[None, :])               # (n, N)
    free_a2 = bool(np.any(rfa.A2 != 0))
    L = np.zeros((12 + 4 * N, 8 * n))
    for m in range(2):
        # unknowns of row m: A0_m0, A0_m1, A1_m0, A1_m1, A2_m0, A2_m1, D_m1 … D_mN
        G = np.zeros((n, 2, 6 + N), dtype=complex)
        for col in range(2):
            for power in range(3):
                G[:, col, 2 * power + col] = basis[:, power]
            G[:, col, 6:] = lag * rfa.E[:, col][None, :]
        columns = list(range(6 + N)) if free_a2 else [0, 1, 2, 3] + list(range(6, 6 + N))
        w = np.tile(1.0 / scale[m], n)                                  # (n·2,)
        G = G.reshape(2 * n, -1)[:, columns]
        Gr = np.vstack([G.real, G.imag]) * np.concatenate([w, w])[:, None]
        solve = np.linalg.pinv(Gr) * np.concatenate([w, w])[None, :]   # (p, 4n): Re, Im
        # the data vector of row m: entries (i, m, n) of Re ΔQ and of Im ΔQ
        rows = np.array([4 * i + 2 * m + c for i in range(n) for c in range(2)])
        targets = []
        for slot in columns:
            if slot < 6:
                power, col = divmod(slot, 2)
                targets.append(4 * power + 2 * m + col)
            else:
                targets.append(12 + m * N + (slot - 6))
        L[np.ix_(targets, rows)] = solve[:, :2 * n]
        L[np.ix_(targets, 4 * n + rows)] = solve[:, 2 * n:]
    return L


# --------------------------------------------------------------------------- state matrix
class _SymbolicRFA:
    """An RFA whose matrices are CasADi symbols (for :func:`aeroelastic_terms`)."""

    def __init__(self, theta: ca.SX, lags: np.ndarray) -> None:
        N = lags.size

        def matrix(start: int, rows: int, cols: int) -> ca.SX:
            return ca.vertcat(*[ca.horzcat(*[theta[start + r * cols + c] for c in range(cols)])
                                for r in range(rows)])
        self.A0, self.A1, self.A2 = matrix(0, 2, 2), matrix(4, 2, 2), matrix(8, 2, 2)
        self.D, self.E = matrix(12, 2, N), matrix(12 + 2 * N, N, 2)
        self.lags = lags
        self.n_lags = N


@dataclass(frozen=True, eq=False)
class _Evaluator:
    """The critical speed of θ on the parametric state matrix (picklable for workers)."""

    matrix: ca.Function       # (v, θ) -> A
    sweep: ca.Function        # matrix mapped over ``speeds``
    derivatives: ca.Function  # (v, θ) -> (A, ∂vec A/∂θ, ∂vec A/∂v)
    keep: np.ndarray
    speeds: np.ndarray
    tol: float
    block: int = 16
    reduction: ConservedReduction | None = None  # the free arms' first integrals, if any

    def restrict(self, A: np.ndarray) -> np.ndarray:
        """The analysed block of A (last two axes): the coupled states, without the
        first integrals (:func:`ersa.flutter.statespace.conserved_reduction`)."""
        A = A[..., self.keep, :][..., :, self.keep]
        return A if self.reduction is None else self.reduction.apply(A)

    def growth(self, v: float, theta: np.ndarray) -> float:
        A = self.restrict(np.array(self.matrix(v, theta)))
        return float(np.max(np.linalg.eigvals(A).real))

    def critical(self, theta: np.ndarray) -> float:
        """v_crit [m/s]: +inf without flutter in the range, :data:`BELOW_RANGE` (NaN) if
        unstable at the lowest speed already (its critical speed lies below the range).

        The sweep goes block by block and stops at the first unstable speed: the same
        first crossing as a full sweep, for a fraction of the eigenvalues.
        """
        n, block = int(self.matrix.size1_out(0)), self.block
        rates: list[np.ndarray] = []
        for start in range(0, self.speeds.size, block):
            speeds = self.speeds[start:start + block]
            padded = np.pad(speeds, (0, block - speeds.size), mode="edge")
            stacked = np.array(self.sweep(padded[None, :], theta)).reshape(n, block, n)
            A = self.restrict(stacked.transpose(1, 0, 2)[:speeds.size])
            rates.append(np.linalg.eigvals(A).real.max(axis=1))
            if np.any(rates[-1] > 0):
                break
        swept = np.concatenate(rates)
        if swept[0] > 0:  # unstable at the lowest speed: v_crit lies below the range
            return BELOW_RANGE
        crossing = first_crossing(swept, self.speeds[:swept.size],
                                  lambda s, _i: self.growth(s, theta), self.tol)
        return math.inf if crossing is None else float(crossing.v)

    def gradient(self, theta: np.ndarray, v: float) -> tuple[np.ndarray, complex]:
        """∂v_crit/∂θ at the crossing v, and the critical eigenvalue, by the implicit
        function theorem with left and right eigenvectors."""
        from scipy.linalg import eig

        A, dtheta, dv = (np.array(x) for x in self.derivatives(v, theta))
        n = A.shape[0]
        values, left, right = eig(self.restrict(A), left=True, right=True)
        j = int(np.argmax(values.real))
        w, u = left[:, j], right[:, j]
        scale = np.conj(w) @ u

        def d_lambda(dA_vec: np.ndarray) -> np.ndarray:
            # vec A is column-major in CasADi: entry (r, c) is row c·n + r
            block = self.restrict(dA_vec.reshape(n, n, -1).transpose(2, 1, 0))
            return np.einsum("r,prc,c->p", np.conj(w), block, u) / scale
        d_v = d_lambda(dv).real[0]
        return -d_lambda(dtheta).real / d_v, complex(values[j])


def _evaluator(config: Config, damper: str | Damper | None, rfa: RationalFunctionApproximation,
               settings: RobustnessSettings) -> _Evaluator:
    """A(v, θ) of the closed loop, derived once with θ symbolic (Eqs. 6, 19, 20)."""
    model = build_model(config, damper, aerodynamics=False)
    nq, N = len(model.coordinate_names), rfa.n_lags
    x, ae, v = ca.SX.sym("x", model.n_states), ca.SX.sym("ae", N), ca.SX.sym("v")
    theta = ca.SX.sym("theta", 12 + 4 * N)
    ih, ia = model.index("h"), model.index("alpha")
    terms = aeroelastic_terms(_SymbolicRFA(theta, rfa.lags), config.air.density,
                              config.section.half_width, x[[ih, ia]],
                              x[[nq + ih, nq + ia]], ae, v)
    # The A2 term acts on the deck's accelerations a: solve the (affine) loop a = q̈(a)
    # instead of editing the mass matrix, as build_model does (Eq. 19).
    # The structure enters by its one linearisation at the operating point (exact for A).
    a = ca.SX.sym("a", 2)
    x_s = operating_point(model, settings.gamma)
    A_s, B_f, residual = jacobians(model, "forced")(
        x_s, np.zeros(model.rhs_forced.size1_in(1)), np.zeros(model.n_wind), v)
    rates = residual + ca.mtimes(A_s, x - x_s) + ca.mtimes(
        B_f, terms.forces - ca.mtimes(terms.added_mass, a))
    loop = rates[[nq + ih, nq + ia]] - a
    solved = -ca.solve(ca.jacobian(loop, a), ca.substitute(loop, a, ca.DM.zeros(2)))
    state = ca.vertcat(x, ae)
    rhs = ca.vertcat(ca.substitute(rates, a, solved), terms.lag_rates)
    x0 = np.concatenate([x_s, np.zeros(N)])
    A = ca.substitute(ca.jacobian(rhs, state), state, ca.DM(x0))
    matrix = ca.Function("A", [v, theta], [A])
    derivatives = ca.Function("dA", [v, theta], [A, ca.jacobian(A, theta),
                                                 ca.jacobian(A, v)])
    speeds = sweep_speeds(settings.v_range, settings.v_step)
    lo, hi = map(float, settings.v_range)
    keep = coupled_states(np.array(matrix(0.5 * (lo + hi), _theta(rfa))))
    # the first integrals are the structure's (no aerodynamic force acts on a free arm):
    # found at the nominal θ, they hold for every θ
    reduction = free_states(model, keep, [
        np.array(matrix(s, _theta(rfa)))[np.ix_(keep, keep)] for s in (lo, 0.5 * (lo + hi), hi)])[1]
    block = min(_BLOCK, speeds.size)
    return _Evaluator(matrix, matrix.map(block), derivatives, keep, speeds, settings.tol,
                      block, reduction if reduction.removed.size else None)


# --------------------------------------------------------------------------- the problem
@dataclass(frozen=True, eq=False)
class PerturbedAero:
    """One perturbed aerodynamics: for extra models of a robust design.

    Attributes
    ----------
    label : str
        ``"worst case"``, ``"corner"`` or ``"sample i"``.
    coefficients : numpy.ndarray, shape (8, functions)
        ξ of each of :data:`DERIVATIVES`.
    derivatives : FlutterDerivatives
        The perturbed derivatives (p-k).
    rfa : RationalFunctionApproximation
        The nominal RFA plus the operator's image (state space; use it as
        ``dataclasses.replace(config, aero=rfa)``).
    v_crit : float or None
        Its critical speed [m/s], where computed.
    """

    label: str
    coefficients: np.ndarray
    derivatives: FlutterDerivatives
    rfa: RationalFunctionApproximation
    v_crit: float | None = None

    def config(self, config: Config) -> Config:
        """``config`` with this aerodynamics (its RFA)."""
        return replace(config, aero=self.rfa)


@dataclass(frozen=True, eq=False)
class RobustnessProblem:
    """Everything a study computes once: nominal data, σ, basis, operator and A(v, θ).

    Build one with :func:`prepare`.
    """

    config: Config
    damper: str | Damper | None
    settings: RobustnessSettings
    derivatives: FlutterDerivatives
    rfa: RationalFunctionApproximation
    sigma: np.ndarray            # (8, n) standard deviation of each derivative [-]
    basis: np.ndarray            # (n, functions)
    theta_map: np.ndarray        # (len θ, 8 · functions): Δθ = theta_map ξ
    relative_map: np.ndarray     # (len θ, 8): Δθ of uniform relative changes ε
    evaluator: _Evaluator
    theta0: np.ndarray           # the nominal θ
    residual_map: np.ndarray = field(repr=False, default=None)  # weighted ΔQ̂ − ΔQ per ξ
    change_map: np.ndarray = field(repr=False, default=None)    # weighted ΔQ per ξ

    @property
    def n_coefficients(self) -> int:
        return len(DERIVATIVES) * self.basis.shape[1]

    def changes(self, xi: np.ndarray) -> np.ndarray:
        """δX_j at the data's points, shape (8, n), for coefficients ξ (8, functions)."""
        return self.sigma * (np.asarray(xi).reshape(len(DERIVATIVES), -1) @ self.basis.T)

    def theta(self, xi: np.ndarray) -> np.ndarray:
        return self.theta0 + self.theta_map @ np.asarray(xi, dtype=float).ravel()

    def perturbed_derivatives(self, xi: np.ndarray) -> FlutterDerivatives:
        """The derivatives changed by δX(ξ) (same points, scatter and policy)."""
        dc = _complex_change(self.changes(xi))
        return replace(self.derivatives, coefficients=self.derivatives.coefficients + dc)

    def perturbed(self, xi: np.ndarray, label: str = "",
                  v_crit: float | None = None) -> PerturbedAero:
        xi = np.asarray(xi, dtype=float).reshape(len(DERIVATIVES), -1)
        rfa = _rfa(self.theta(xi), self.rfa.lags, f"{self.rfa.source} perturbed".strip())
        return PerturbedAero(label, xi, self.perturbed_derivatives(xi), rfa, v_crit)

    def rfa_residual(self, xi: np.ndarray) -> np.ndarray:
        """‖w (ΔQ̂ − ΔQ)‖ / ‖w ΔQ‖ of each sample: the part of the perturbation of the
        derivatives that the RFA's image (fixed lags and E) does not follow, with the fit's
        weights w; 0 where the RFA follows it exactly. ``xi``: (samples, 8, functions)."""
        xi = np.asarray(xi, dtype=float).reshape(-1, self.n_coefficients)
        change = np.linalg.norm(xi @ self.change_map.T, axis=1)
        missed = np.linalg.norm(xi @ self.residual_map.T, axis=1)
        return np.divide(missed, change, out=np.zeros_like(change), where=change > 0)

    def critical_speed(self, xi: np.ndarray) -> float:
        """v_crit [m/s] of coefficients ξ by the settings' method."""
        if self.settings.method == "statespace":
            return self.evaluator.critical(self.theta(xi))
        return _pk(self.config, self.damper, self.perturbed_derivatives(xi), self.settings)


def _complex_change(changes: np.ndarray) -> np.ndarray:
    """Δc (n, 2, 2) of changes δX_j (8, n) of Scanlan's derivatives (Eqs. 16–17)."""
    dc = np.zeros((changes.shape[1], 2, 2), dtype=complex)
    for j, name in enumerate(DERIVATIVES):
        (m, n), factor, part = _PLACE[name]
        dc[:, m, n] += factor * changes[j] * (1j if part else 1.0)
    return dc


def _scanlan_values(derivatives: FlutterDerivatives) -> np.ndarray:
    values = derivatives.to_scanlan()
    return np.stack([values[name] for name in DERIVATIVES])


def standard_deviation(derivatives: FlutterDerivatives, settings: RobustnessSettings
                       ) -> np.ndarray:
    """σ_j of each of :data:`DERIVATIVES` at the data's points, shape (8, n).

    The relative scatter times |X_j|, or (``from_data``) the sample standard deviation of
    the repeated rows, interpolated linearly in V* to the points measured once.

    Parameters
    ----------
    derivatives : FlutterDerivatives
    settings : RobustnessSettings

    Examples
    --------
    >>> from ersa.rfa import flat_plate_derivatives
    >>> fd = flat_plate_derivatives()
    >>> sigma = standard_deviation(fd, RobustnessSettings(scatter=0.1))
    >>> bool(np.allclose(sigma[DERIVATIVES.index("H1")], 0.1 * abs(fd.to_scanlan()["H1"])))
    True
    """
    if not settings.from_data:
        s = settings.relative_scatter()
        return np.array([[s[name]] for name in DERIVATIVES]) * np.abs(
            _scanlan_values(derivatives))
    repeated = np.asarray(derivatives.counts) > 1
    source = derivatives.source or "derivatives"
    if not derivatives.scatter or not np.any(repeated):
        raise ConfigError(source, "", "--scatter-from-data needs repeated measurements (rows "
                                      "at the same reduced velocity); none are given")
    # points measured once take the scatter interpolated in V* between repeated points
    v = derivatives.reduced_velocity
    order = np.argsort(v[repeated])
    sigma = np.zeros((len(DERIVATIVES), v.size))
    for j, name in enumerate(DERIVATIVES):
        if name in derivatives.scatter:
            known = np.asarray(derivatives.scatter[name])[repeated]
            sigma[j] = np.interp(v, v[repeated][order], known[order])
    return sigma


def prepare(config: Config, damper: str | Damper | None,
            settings: RobustnessSettings | None = None) -> RobustnessProblem:
    """Build the study once: nominal derivatives and RFA, σ, the operator, A(v, θ).

    Parameters
    ----------
    config : Config
    damper : str or Damper or None
        As for :func:`ersa.build_model`.
    settings : RobustnessSettings, optional

    Examples
    --------
    >>> import ersa
    >>> config = ersa.load_config(ersa.example_path())
    >>> problem = prepare(config, "rmd", RobustnessSettings(samples=3))
    >>> speeds = run_samples(problem, draw_coefficients(problem.settings))
    >>> speeds.shape, bool(abs(problem.critical_speed(np.zeros((8, 3))) - 49.83) < 0.01)
    ((3,), True)
    """
    settings = settings or RobustnessSettings()
    if config.structure is not None:
        raise ConfigError(config.source, "structure", "the robustness study perturbs the "
                          "section's derivatives (docs/robustness.md); span models are not "
                          "supported yet")
    if settings.from_data and not isinstance(config.aero, DerivativeAero):
        raise ConfigError(config.source, "aero.model", "--scatter-from-data needs measured "
                          "derivatives (model = \"derivatives\") with repeated rows")
    config = with_aero_model(config, "robustness")
    rfa = config_rfa(config)  # the description's one aerodynamic model, checked against p-k
    derivatives = aero_derivatives(config.aero)
    sigma = standard_deviation(derivatives, settings)
    basis = perturbation_basis(derivatives.reduced_velocity, settings.functions)
    scale = np.abs(derivatives.transfer_matrix()).max(axis=0)
    L = rfa_operator(rfa, derivatives.k, scale)
    k2 = derivatives.k**2

    def theta_change(changes: np.ndarray) -> np.ndarray:
        dq = k2[:, None, None] * _complex_change(changes)
        return L @ np.concatenate([dq.real.ravel(), dq.imag.ravel()])

    functions = basis.shape[1]
    theta_map = np.zeros((L.shape[0], len(DERIVATIVES) * functions))
    for p in range(theta_map.shape[1]):  # linear in ξ: one column per coefficient
        xi = np.zeros(theta_map.shape[1])
        xi[p] = 1.0
        theta_map[:, p] = theta_change(sigma * (xi.reshape(-1, functions) @ basis.T))
    values = _scanlan_values(derivatives)
    relative_map = np.stack([theta_change(np.eye(len(DERIVATIVES))[j][:, None] * values)
                             for j in range(len(DERIVATIVES))], axis=1)
    # the RFA's weighted change at the points for each coefficient, against the asked one
    weights = np.concatenate([np.tile(1.0 / np.where(scale > 0, scale, 1.0).ravel(),
                                      derivatives.k.size)] * 2)
    theta0 = _theta(rfa)
    q0 = rfa.evaluate(derivatives.k)
    image = np.zeros((weights.size, theta_map.shape[1]))
    change = np.zeros_like(image)
    for p in range(theta_map.shape[1]):
        xi = np.zeros(theta_map.shape[1])
        xi[p] = 1.0
        dq_hat = _rfa(theta0 + theta_map[:, p], rfa.lags).evaluate(derivatives.k) - q0
        dq = k2[:, None, None] * _complex_change(sigma * (xi.reshape(-1, functions) @ basis.T))
        image[:, p] = np.concatenate([dq_hat.real.ravel(), dq_hat.imag.ravel()])
        change[:, p] = np.concatenate([dq.real.ravel(), dq.imag.ravel()])
    evaluator = _evaluator(config, damper, rfa, settings)
    return RobustnessProblem(config, damper, settings, derivatives, rfa, sigma, basis,
                             theta_map, relative_map, evaluator, theta0,
                             weights[:, None] * (image - change), weights[:, None] * change)


def _pk(config: Config, damper, derivatives: FlutterDerivatives,
        settings: RobustnessSettings) -> float:
    from ersa.flutter.pk import pk_critical_speed

    result = pk_critical_speed(config, damper, derivatives, v_range=settings.v_range,
                               v_step=settings.v_step, gamma=settings.gamma,
                               tol=settings.tol)
    if result.v_crit is None:
        return BELOW_RANGE if result.unstable_at_lowest_speed else math.inf
    return float(result.v_crit)


# --------------------------------------------------------------------------- sampling
def draw_coefficients(settings: RobustnessSettings) -> np.ndarray:
    """ξ of every sample, shape (samples, 8, functions): N(0, 1) truncated at ±truncation,
    by the inverse CDF of uniform draws from ``default_rng(seed)`` (one draw per ξ).

    Examples
    --------
    >>> xi = draw_coefficients(RobustnessSettings(samples=4, seed=1))
    >>> xi.shape, bool(np.abs(xi).max() <= 3.0)
    ((4, 8, 3), True)
    """
    from scipy.special import ndtr, ndtri

    rng = np.random.default_rng(settings.seed)
    u = rng.random((settings.samples, len(DERIVATIVES), settings.functions))
    edge = ndtr(-settings.truncation)
    return ndtri(edge + u * (1.0 - 2.0 * edge))


def _sample_task(problem: RobustnessProblem, coefficients: np.ndarray) -> np.ndarray:
    return np.array([problem.critical_speed(xi) for xi in coefficients])


def run_samples(problem: RobustnessProblem, coefficients: np.ndarray, *,
                executor: Executor | None = None, workers: int | None = None) -> np.ndarray:
    """The critical speed of each sample, through ``executor`` (or a pool of ``workers``
    processes; one worker runs here). Contiguous chunks keep the order."""
    if executor is None:
        check_workers(workers)
    elif workers is not None and workers < 1:
        raise InputError(f"workers must be at least 1, got {workers}", "workers")
    n = len(coefficients)
    workers = workers or (1 if executor is None else min(n, os.cpu_count() or 1))
    chunks = [c for c in np.array_split(coefficients, min(workers, n)) if len(c)]
    if executor is None and len(chunks) == 1:
        return _sample_task(problem, chunks[0])
    own = executor is None
    pool = process_pool(len(chunks)) if own else executor
    finished = False
    try:
        futures = [pool.submit(_sample_task, problem, chunk) for chunk in chunks]
        samples = np.concatenate([future.result() for future in futures])
        finished = True
        return samples
    finally:
        if own:  # on a signal or an error the workers are ended, not waited for
            stop_pool(pool, finished)


# --------------------------------------------------------------------------- result
@dataclass(frozen=True, eq=False)
class RobustnessResult:
    """The critical speed under uncertain derivatives.

    Attributes
    ----------
    v_crit_nominal : float
        Critical speed of the nominal derivatives [m/s].
    samples : numpy.ndarray
        Critical speed of each sample [m/s] (+inf: no flutter in the range; NaN,
        :data:`BELOW_RANGE`: unstable at the lowest searched speed already, counted by
        :attr:`below_range` and kept out of the quantiles).
    coefficients : numpy.ndarray
        ξ of each sample, shape (samples, 8, functions).
    sensitivities : dict
        ∂v_crit/∂ε_j [m/s] for X_j → (1 + ε_j) X_j uniformly in V*, by name.
    worst_case : PerturbedAero
        The lowest critical speed over the box |ξ| ≤ truncation.
    corner : PerturbedAero
        The corner of the box that the sensitivities point to (the search's start).
    problem : RobustnessProblem
    warnings : tuple of str
        One line each, for the user (samples below the range).
    """

    v_crit_nominal: float
    samples: np.ndarray
    coefficients: np.ndarray
    sensitivities: dict[str, float]
    worst_case: PerturbedAero
    corner: PerturbedAero
    problem: RobustnessProblem
    details: dict = field(default_factory=dict)
    warnings: tuple[str, ...] = ()

    @property
    def below_range(self) -> int:
        """Samples unstable at the lowest searched speed (critical speed below the range)."""
        return int(np.count_nonzero(np.isnan(self.samples)))

    def quantiles(self, percents: Sequence[float] = (5.0, 50.0, 95.0)
                  ) -> dict[str, float | None]:
        """Quantiles of the critical speed [m/s] over the samples with a critical speed in
        or above the range, keyed by percent (``"5"``, …); None if there is none.

        Samples unstable at the lowest searched speed (:attr:`below_range`) have no value
        and are left out (the result's ``warnings`` say how many). Linear interpolation
        between samples; with samples without flutter in the range (+inf) the nearest
        sample below (inverted CDF), so that inf − inf never arises.
        """
        valued = self.samples[~np.isnan(self.samples)]
        if valued.size == 0:
            return {f"{p:g}": None for p in percents}
        method = "linear" if np.all(np.isfinite(valued)) else "inverted_cdf"
        return {f"{p:g}": float(np.quantile(valued, p / 100.0, method=method))
                for p in percents}

    def conservative_quantile(self, percent: float) -> float | None:
        """The ``percent`` quantile [m/s] of all samples, those unstable at the lowest
        searched speed ranked below every other (inverted CDF); None when it falls among
        them (it lies below the range). For a requirement on the quantile, where leaving
        those samples out would be unconservative (``ersa verify --robust``)."""
        if not self.below_range:
            return self.quantiles([percent])[f"{percent:g}"]
        ranked = np.sort(_ranked(self.samples))
        value = float(np.quantile(ranked, percent / 100.0, method="inverted_cdf"))
        return None if value == -math.inf else value

    def probability_below(self, v: float | np.ndarray) -> np.ndarray | float:
        """P(v_crit < v), the empirical distribution of all samples, for v in the searched
        range: a sample unstable at its lowest speed counts as below every such v."""
        ordered = np.sort(self.samples[~np.isnan(self.samples)])
        p = (np.searchsorted(ordered, np.asarray(v, dtype=float), side="left")
             + self.below_range) / self.samples.size
        return float(p) if np.ndim(p) == 0 else p

    def curve(self) -> tuple[np.ndarray, np.ndarray]:
        """(v, P(v_crit ≤ v)) at the sorted finite samples: the distribution as a curve
        (starting at the share of the samples below the range)."""
        v = np.sort(self.samples[np.isfinite(self.samples)])
        return v, (self.below_range + np.arange(1, v.size + 1)) / self.samples.size

    def design_models(self, lowest: int = 3) -> list[PerturbedAero]:
        """Perturbed aerodynamics for a robust design: the worst case, the corner and the
        ``lowest`` samples with the lowest critical speeds (those below the range first)."""
        order = np.argsort(_ranked(self.samples))[:lowest]
        return [self.worst_case, self.corner] + [
            self.problem.perturbed(self.coefficients[i], f"sample {i}",
                                   _value(self.samples[i])) for i in order]

    def summary(self) -> dict:
        """The figures ``ersa robustness --json`` prints."""
        v, p = self.curve()
        worst = self.worst_case
        return {
            "v_crit_nominal": self.v_crit_nominal,
            "samples": [_value(v) for v in self.samples],
            "below_range": self.below_range,
            "quantiles": self.quantiles(),
            "worst_case": {"v_crit": worst.v_crit,
                           "below_range": worst.v_crit is None,
                           "coefficients": {name: worst.coefficients[j].tolist()
                                            for j, name in enumerate(DERIVATIVES)},
                           "relative_change": _relative_change(self.problem,
                                                               worst.coefficients)},
            "sensitivities": self.sensitivities,
            "probability_below": {"v": v.tolist(), "p": p.tolist()},
            "method": self.problem.settings.method,
            "settings": {"scatter": self.problem.settings.relative_scatter()
                         if not self.problem.settings.from_data else "from data",
                         "samples": int(self.samples.size),
                         "seed": self.problem.settings.seed,
                         "functions": self.problem.settings.functions,
                         "truncation": self.problem.settings.truncation},
            "warnings": list(self.warnings),
            **self.details,
        }


def _ranked(v: np.ndarray | float) -> np.ndarray | float:
    """Critical speeds for ordering: a sample below the range (NaN) before every other."""
    return np.where(np.isnan(v), -np.inf, v)


def _value(v: float) -> float | None:
    """A critical speed for output: None for one below the range (it has no value)."""
    return None if math.isnan(v) else float(v)


def _relative_change(problem: RobustnessProblem, xi: np.ndarray) -> dict[str, dict]:
    """Largest and smallest relative change δX_j / |X_j| of each derivative over V*."""
    values = np.abs(_scanlan_values(problem.derivatives))
    change = problem.changes(xi) / np.where(values > 0, values, np.inf)
    return {name: {"min": float(change[j].min()), "max": float(change[j].max())}
            for j, name in enumerate(DERIVATIVES)}


def _sensitivities(problem: RobustnessProblem, v: float) -> tuple[np.ndarray, np.ndarray]:
    """(∂v/∂ε (8,), ∂v/∂ξ (8·functions,)) at the nominal derivatives.

    ∂v/∂ξ, which only points the worst-case search, always comes from the eigenvalue
    gradient of the state-space model; with ``method="pk"``, ∂v/∂ε are central finite
    differences of p-k (it has no eigenvalue gradient).
    """
    v_ss = v if problem.settings.method == "statespace" else \
        problem.evaluator.critical(problem.theta0)
    if math.isfinite(v_ss) and v_ss > problem.evaluator.speeds[0]:
        grad, _ = problem.evaluator.gradient(problem.theta0, v_ss)
    else:  # no crossing inside the range: nothing to differentiate
        grad = np.zeros(problem.theta0.size)
    if problem.settings.method == "statespace":
        return grad @ problem.relative_map, grad @ problem.theta_map
    step = 1e-3
    values = _scanlan_values(problem.derivatives)
    by_relative = np.zeros(len(DERIVATIVES))
    for j in range(len(DERIVATIVES)):
        speeds = []
        for sign in (1.0, -1.0):
            dc = _complex_change(sign * step * np.eye(len(DERIVATIVES))[j][:, None] * values)
            changed = replace(problem.derivatives,
                              coefficients=problem.derivatives.coefficients + dc)
            speeds.append(_pk(problem.config, problem.damper, changed, problem.settings))
        by_relative[j] = (speeds[0] - speeds[1]) / (2 * step)
    return by_relative, grad @ problem.theta_map


def _search(problem: RobustnessProblem, x0: np.ndarray) -> tuple[np.ndarray, float]:
    """L-BFGS-B on the box |ξ| ≤ truncation, on the state-space model with its eigenvalue
    gradient: (ξ, v_crit)."""
    from scipy.optimize import minimize

    beta = problem.settings.truncation
    evaluator = problem.evaluator

    def objective(xi: np.ndarray) -> tuple[float, np.ndarray]:
        theta = problem.theta(xi)
        v = evaluator.critical(theta)
        if math.isnan(v):  # below the range: lower than any speed in it (no gradient)
            return float(evaluator.speeds[0]) - 1.0, np.zeros(xi.size)
        if not math.isfinite(v) or v <= evaluator.speeds[0]:
            return v if math.isfinite(v) else 1e6, np.zeros(xi.size)
        grad, _ = evaluator.gradient(theta, v)
        return v, grad @ problem.theta_map

    result = minimize(objective, np.ravel(x0), jac=True, method="L-BFGS-B",
                      bounds=[(-beta, beta)] * problem.n_coefficients,
                      options={"maxiter": 200, "ftol": 1e-12, "gtol": 1e-9})
    x = np.clip(result.x, -beta, beta)
    return x, evaluator.critical(problem.theta(x))


def _worst_case(problem: RobustnessProblem, corner: np.ndarray, corner_v: float,
                samples: np.ndarray, coefficients: np.ndarray
                ) -> tuple[np.ndarray, float, dict]:
    """The lowest v_crit over the box |ξ| ≤ truncation: the search from the corner,
    restarted from any sample found lower; never above the corner or a sample.

    With ``method="pk"`` the search runs on the state-space model and its optimum is
    evaluated by p-k; the lowest of it, the corner and the samples is kept.
    """
    pk = problem.settings.method == "pk"
    x, v = _search(problem, corner)
    if pk:
        v = problem.critical_speed(x)
    candidates = [(v, x, "search"), (corner_v, np.ravel(corner), "corner")]
    restarts = 0
    ranked = _ranked(samples)

    def best() -> float:
        return min(float(_ranked(c[0])) for c in candidates)
    while not pk and samples.size and float(ranked.min()) < best() and restarts < 5:
        restarts += 1
        i = int(np.argmin(ranked))
        candidates.append((*reversed(_search(problem, coefficients[i])), "search"))
        candidates.append((float(samples[i]), coefficients[i].ravel(), f"sample {i}"))
    if pk and samples.size:
        i = int(np.argmin(ranked))
        candidates.append((float(samples[i]), coefficients[i].ravel(), f"sample {i}"))
    best_v, best_x, found = min(candidates, key=lambda c: float(_ranked(c[0])))
    assert not samples.size or float(_ranked(best_v)) <= float(ranked.min()) + \
        problem.settings.tol, "the worst case lies above a sample"
    return best_x, best_v, {"restarts": restarts, "found_by": found}


def robustness(config: Config, damper: str | Damper | None,
               settings: RobustnessSettings | None = None, *,
               executor: Executor | None = None, workers: int | None = None,
               problem: RobustnessProblem | None = None) -> RobustnessResult:
    """The critical speed under uncertain flutter derivatives: Monte Carlo, sensitivities
    and the worst case (docs/robustness.md).

    Parameters
    ----------
    config : Config
    damper : str or Damper or None
        As for :func:`ersa.build_model`, with its controller.
    settings : RobustnessSettings, optional
    executor : concurrent.futures.Executor, optional
        Runs the chunks of samples, e.g. ``distributed.Client(...).get_executor()``.
    workers : int, optional
        Processes of a local pool (and chunks); one by default (this process).
    problem : RobustnessProblem, optional
        A study already prepared by :func:`prepare` (with the same settings).

    Examples
    --------
    >>> import ersa
    >>> from ersa.robustness import RobustnessSettings, robustness
    >>> config = ersa.load_config(ersa.example_path())
    >>> result = robustness(config, None, RobustnessSettings(scatter=0.05, samples=20))
    >>> round(result.v_crit_nominal, 1)
    39.1
    >>> bool(result.worst_case.v_crit <= result.samples.min())
    True
    """
    if executor is None:  # before any work
        check_workers(workers)
    problem = problem or prepare(config, damper, settings)
    settings = problem.settings
    zero = np.zeros((len(DERIVATIVES), settings.functions))
    nominal = problem.critical_speed(zero)
    lowest = float(settings.v_range[0])
    if math.isnan(nominal):
        raise ErsaError(f"robustness of {config.source or 'the description'}: the nominal "
                        f"model ({settings.method}) is already unstable at the lowest searched "
                        f"speed "
                        f"{lowest:g} m/s; its critical speed lies below the range, so nothing "
                        f"can be perturbed about it (compare ersa flutter --method pk, lower "
                        f"the start of v_range)")
    coefficients = draw_coefficients(settings)
    samples = run_samples(problem, coefficients, executor=executor, workers=workers)
    by_relative, by_xi = _sensitivities(problem, nominal)
    beta = settings.truncation
    corner_xi = -beta * np.sign(by_xi)
    corner_v = problem.critical_speed(corner_xi)
    worst_xi, worst_v, info = _worst_case(problem, corner_xi, corner_v, samples, coefficients)
    sensitivities = {name: float(by_relative[j]) for j, name in enumerate(DERIVATIVES)}
    residual = problem.rfa_residual(coefficients)
    warnings = []
    below = int(np.count_nonzero(np.isnan(samples)))
    if below:
        warnings.append(f"{below} of {samples.size} samples are unstable at the lowest "
                        f"searched speed {lowest:g} m/s: their critical speeds lie below the "
                        f"range and are left out of the quantiles (lower the start of "
                        f"v_range to place them)")
    for label, v in (("the worst case", worst_v), ("the corner of the sensitivities",
                                                   corner_v)):
        if math.isnan(v):
            warnings.append(f"{label} is unstable at the lowest searched speed {lowest:g} "
                            f"m/s: its critical speed lies below the range")
    return RobustnessResult(nominal, samples, coefficients, sensitivities,
                            problem.perturbed(worst_xi, "worst case", _value(worst_v)),
                            problem.perturbed(corner_xi, "corner", _value(corner_v)), problem,
                            {"worst_case_search": info,
                             "rfa_residual": {"median": float(np.median(residual)),
                                              "max": float(residual.max())}},
                            tuple(warnings))


def robust_models(config: Config, damper: str | Damper | None,
                  settings: RobustnessSettings | None = None, *, lowest: int = 3,
                  workers: int | None = None) -> list[PerturbedAero]:
    """Perturbed aerodynamics for a robust design (``ersa design --robust``).

    Runs :func:`robustness` and returns the worst case, the corner of the sensitivities
    and the ``lowest`` samples with the lowest critical speeds, each with its perturbed
    derivatives, its RFA and ``config(config)`` (the description with that RFA), to add as
    extra models of a multi-model design.

    Parameters
    ----------
    config : Config
    damper : str or Damper or None
        The damper (and controller) the study runs on, e.g. the current design.
    settings : RobustnessSettings, optional
    lowest : int
        How many of the lowest samples to include.
    workers : int, optional
        Processes of the Monte Carlo.

    Examples
    --------
    >>> import ersa
    >>> from ersa.robustness import RobustnessSettings, robust_models
    >>> config = ersa.load_config(ersa.example_path())
    >>> models = robust_models(config, "rmd", RobustnessSettings(samples=10), lowest=1)
    >>> [m.label for m in models][:2], len(models)
    (['worst case', 'corner'], 3)
    >>> speeds = [ersa.critical_speed(ersa.build_model(m.config(config), "rmd"),
    ...                               v_range=(1.0, 150.0)).v_crit for m in models]
    >>> bool(max(abs(v - m.v_crit) for v, m in zip(speeds, models)) < 0.02)
    True
    """
    return robustness(config, damper, settings, workers=workers).design_models(lowest)
