"""Fitting the rational function approximation of Eq. (18) to flutter derivatives.

Q(k) ≈ A0 + ik A1 + (ik)² A2 + D (ikI + R)⁻¹ E ik

* **Roger's method** (:func:`fit_roger`): every element gets its own lag coefficients;
  with the lags given the fit is one linear least-squares problem. In the form of
  Eq. (18) that is D = [A3 A4 …], E = [I; I; …] and R = diag(R1, R1, R2, R2, …).
* **Karpel's minimum-state method** (:func:`fit_minimum_state`): N lag states, D (2×N)
  and E (N×2). Given the lags R and the directions of E's rows (a row's length is D's),
  A0, A1, A2 and D are linear: they are solved in closed form inside the residual, and
  Levenberg–Marquardt-type least squares (scipy's trust-region reflective, in the lag
  box) runs over the 2N remaining parameters from several starts — variable projection
  (Golub & Pereyra), which finds the joint optimum of all parameters.

Constraints (:class:`~ersa.rfa.constraints.FitConstraints`): a prescribed A0 = Q(0),
A2 = 0, weights per frequency or frequency range, and a bound on the aerodynamic mass
sym(A2) ⪯ (1 − margin) · mass ratio, which keeps the total mass matrix positive definite.
The bound is an LMI on the symmetric part of A2; when it is active, the final linear
problem is posed in cvxpy and solved by Clarabel (the search uses the same problem's
exact solution on the boundary of the LMI, see :func:`_bounded_lstsq`). Residuals are
scaled per element by 1 / max_k |Q_mn|, the same normalisation as the reported errors.

A search solves thousands of these problems, each a few hundred rows by a dozen columns:
the fits run with one BLAS thread (:func:`ersa.numerics.single_threaded_blas`), and the
boundary search works on the QR triangle of its data, a dozen rows.
"""

from __future__ import annotations

import inspect
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from ersa.errors import InputError
from ersa.numerics import single_threaded_blas, solve_convex, solved
from ersa.rfa.approximation import MAX_LAGS, RationalFunctionApproximation
from ersa.rfa.constraints import FitConstraints
from ersa.rfa.derivatives import ELEMENTS, FlutterDerivatives

__all__ = ["FitConstraints", "PointwiseError", "RFAFit", "fit_error_at", "fit_errors",
           "fit_minimum_state", "fit_rfa", "fit_roger", "lag_bounds", "pointwise_errors"]

_A2 = (8, 9, 10, 11)  # θ = (A0, A1, A2 row by row, lag coefficients …): A2's entries
COINCIDENT = 1e-2
"""Relative distance below which two lags coincide, or a lag sits at a bound (warned)."""


@dataclass(frozen=True, eq=False)
class RFAFit:
    """A fitted RFA and how well it fits.

    Attributes
    ----------
    rfa : RationalFunctionApproximation
    element_errors : dict
        Per element (``"hh"``, ``"ha"``, ``"ah"``, ``"aa"``): max_k |Q̂ − Q| / max_k |Q|
        over the data's reduced frequencies.
    max_rel_error : float
        The largest of ``element_errors``.
    method : str
    seconds : float
        Wall time of the fit [s].
    evaluations : int
        Residual evaluations of the search (lag sets tried).
    warnings : tuple of str
        One line each: a lag at a bound of the search, two coincident lags, an active
        mass bound, a large error.
    data : FlutterDerivatives
        The fitted data.
    """

    rfa: RationalFunctionApproximation
    element_errors: dict[str, float]
    max_rel_error: float
    method: str
    seconds: float
    evaluations: int = 0
    details: dict = field(default_factory=dict)
    warnings: tuple[str, ...] = ()
    data: FlutterDerivatives | None = None

    @property
    def lags(self) -> np.ndarray:
        return self.rfa.lags

    def error_at(self, reduced_frequency: float) -> float:
        """The fit's largest relative error at k (e.g. the flutter frequency), against the
        data's interpolant; see :func:`fit_error_at`."""
        if self.data is None:
            raise ValueError("this fit does not hold its data")
        return fit_error_at(self.rfa, self.data, reduced_frequency)

    def summary(self, error_at: Sequence[float] = ()) -> dict:
        """The figures ``ersa fit-rfa --json`` prints (``error_at``: k where to report)."""
        check_error_points(error_at)
        rfa = self.rfa
        out = {"method": self.method, "max_rel_error": self.max_rel_error,
               "element_errors": self.element_errors, "lags": rfa.lags.tolist(),
               "A0": rfa.A0.tolist(), "A1": rfa.A1.tolist(), "A2": rfa.A2.tolist(),
               "D": rfa.D.tolist(), "E": rfa.E.tolist(), "seconds": self.seconds,
               "evaluations": self.evaluations, "warnings": list(self.warnings),
               "mass_bound_active": bool(self.details.get("mass_bound_active", False))}
        if self.data is not None:
            out["k_range"] = [float(self.data.k[0]), float(self.data.k[-1])]
            out["pointwise"] = {name: {"error": e.error, "v_star": e.reduced_velocity,
                                       "k": e.reduced_frequency}
                                for name, e in pointwise_errors(rfa, self.data).items()}
        out["error_at"] = [{"k": float(k), "error": self.error_at(k)} for k in error_at]
        return out


def fit_errors(rfa: RationalFunctionApproximation, data: FlutterDerivatives
               ) -> dict[str, float]:
    """Per-element max_k |Q̂ − Q| / max_k |Q| of an RFA against data."""
    q = data.transfer_matrix()
    diff = np.abs(rfa.evaluate(data.k) - q).max(axis=0)
    scale = np.abs(q).max(axis=0)
    return {name: float(diff.flat[i] / scale.flat[i]) for i, name in enumerate(ELEMENTS)}


def check_error_points(points: Sequence[float] | None) -> None:
    """Refuse reduced frequencies where a fit's error cannot be reported: each must be a
    positive, finite k (checked before a fit, so that nothing is computed in vain)."""
    bad = [k for k in points or () if not (k > 0 and np.isfinite(k))]
    if bad:
        raise InputError(f"reduced frequencies must be positive and finite, got "
                         f"{', '.join(f'{k:g}' for k in bad)}", "error_at")


@dataclass(frozen=True)
class PointwiseError:
    """The largest pointwise error of one derivative over the data.

    Attributes
    ----------
    name : str
        Scanlan's name (``"H1"`` … ``"A4"``).
    error : float
        max over the data of |X̂*(V*) − X*(V*)| / |c_mn(V*)| (see :func:`pointwise_errors`).
    reduced_velocity : float
        V* = U/(fB) = π/k where it occurs.
    reduced_frequency : float
        k = ωb/U there.
    """

    name: str
    error: float
    reduced_velocity: float
    reduced_frequency: float


def pointwise_errors(rfa: RationalFunctionApproximation, data: FlutterDerivatives
                     ) -> dict[str, PointwiseError]:
    """Each Scanlan derivative's largest error relative to its element's local size.

    At every data point, derivative X* of element c_mn (H4*, H1* of c_hh; H3*, H2* of c_hα;
    A4*, A1* of c_αh; A3*, A2* of c_αα, Eqs. 16–17) has the error

        e_X(V*) = |X̂*(V*) − X*(V*)| / √(X_re*(V*)² + X_im*(V*)²),

    X̂* the RFA's, X_re*, X_im* the data's two derivatives of that element: the error
    against the element's own magnitude |c_mn| at that V* (up to the factor of Eqs. 16–17),
    so a derivative that crosses zero does not make it infinite. Unlike
    :func:`fit_errors`, which divides by max_k |Q_mn| over the whole table, it shows a
    misfit where the element is small (at high V* for c_hh). An element zero at a point
    (both derivatives zero) has there the error |X̂*| over the element's largest magnitude.

    Returns
    -------
    dict
        Name → :class:`PointwiseError`, in Scanlan's order H1* … A4*.

    Examples
    --------
    >>> from ersa.rfa.theodorsen import flat_plate_derivatives
    >>> fit = fit_roger(flat_plate_derivatives(), [0.1, 0.4])
    >>> worst = pointwise_errors(fit.rfa, fit.data)["H1"]
    >>> bool(worst.error < 0.03), bool(2 <= worst.reduced_velocity <= 20)
    (True, True)
    """
    from ersa.rfa.notation import SCANLAN_COLUMNS, SCANLAN_MAP, complex_to_scanlan

    measured = complex_to_scanlan(data.coefficients)
    fitted = complex_to_scanlan(rfa.evaluate(data.k) / data.k[:, None, None] ** 2)
    out = {}
    for _element, (_factor, re, im) in SCANLAN_MAP.items():
        size = np.hypot(measured[re], measured[im])
        size = np.where(size > 0, size, size.max() if size.max() > 0 else 1.0)
        for name in (re, im):
            e = np.abs(fitted[name] - measured[name]) / size
            i = int(np.argmax(e))
            out[name] = PointwiseError(name, float(e[i]), float(data.reduced_velocity[i]),
                                       float(data.k[i]))
    return {name: out[name] for name in SCANLAN_COLUMNS}


def fit_error_at(rfa: RationalFunctionApproximation, data: FlutterDerivatives,
                 reduced_frequency: float,
                 truth: Callable[[float], np.ndarray] | None = None) -> float:
    """max over the elements of |Q̂(k) − Q(k)| / max_k |Q| at one k = ωb/U.

    Q(k) is the data's interpolant (the data point itself at a sampled k); outside the
    data's range it is extrapolated, so the figure means less there.

    Parameters
    ----------
    rfa : RationalFunctionApproximation
    data : FlutterDerivatives
    reduced_frequency : float
        k = ωb/U, e.g. the flutter frequency.
    truth : callable, optional
        Q(k) where a closed form exists (Theodorsen's plate), instead of the interpolant.

    Examples
    --------
    >>> from ersa.rfa.theodorsen import flat_plate_derivatives
    >>> fit = fit_roger(flat_plate_derivatives(), [0.1, 0.4])
    >>> fit_error_at(fit.rfa, fit.data, 0.3) < 0.03
    True
    """
    k = float(reduced_frequency)
    q = data.transfer_matrix()
    scale = np.abs(q).max(axis=0)
    scale[scale == 0] = 1.0
    hit = np.isclose(data.k, k, rtol=1e-12, atol=0)
    if truth is not None:
        exact = truth(k)
    else:
        exact = q[np.argmax(hit)] if hit.any() else data.interpolate(k)
    return float(np.max(np.abs(rfa.evaluate(k) - exact) / scale))


def lag_bounds(k: np.ndarray) -> tuple[float, float]:
    """The box of the lag terms R: [k_min / 100, 10 k_max].

    A lag far above the sampled reduced frequencies only mimics the mass term
    (ik/(ik + R) ≈ ik/R − (ik)²/R²) with huge cancelling coefficients, and makes the
    time-domain model stiff (decay v R / b); one far below acts as a second stiffness.
    """
    return float(np.min(k)) / 100.0, 10.0 * float(np.max(k))


# --------------------------------------------------------------------------- linear core
@dataclass(frozen=True)
class _Problem:
    """Data of a fit: k, Q, the residual weights w_k / max|Q_mn| per element, the fixed
    entries of θ, the mass bound and the lag box."""

    k: np.ndarray
    q: np.ndarray
    weights: np.ndarray        # (n, 2, 2)
    fixed: dict[int, float]
    bound: np.ndarray | None   # sym(A2) ⪯ bound
    box: tuple[float, float]
    constraints: FitConstraints

    @classmethod
    def build(cls, data: FlutterDerivatives, constraints: FitConstraints) -> _Problem:
        c = constraints
        w = c.weights(data.k)
        if w.shape != data.k.shape or np.any(w < 0) or not np.all(np.isfinite(w)):
            raise InputError("frequency weights must be finite, not negative, one per k")
        if c.weight_range is not None and not (
                len(c.weight_range) == 2 and 0 <= c.weight_range[0] < c.weight_range[1]):
            raise InputError(f"weight_range must be [k_lo, k_hi] with 0 <= k_lo < k_hi, "
                             f"got {list(c.weight_range)}", "weight_range")
        if not (np.isfinite(c.weight) and c.weight > 0):
            raise InputError(f"the range weight must be positive, got {c.weight}", "weight")
        if not 0.0 <= c.mass_margin < 1.0:
            raise InputError(f"mass_margin must be in [0, 1), got {c.mass_margin}", "mass_margin")
        fixed: dict[int, float] = {}
        if c.steady_state is not None:
            steady = np.asarray(c.steady_state, dtype=float)
            if steady.shape != (2, 2) or not np.all(np.isfinite(steady)):
                raise InputError("the prescribed steady state A0 must be finite, 2 x 2",
                                 "steady_state")
            fixed.update(enumerate(steady.ravel().tolist()))
        if c.no_mass_term:
            fixed.update({i: 0.0 for i in _A2})
        bound = c.mass_bound()
        if bound is not None:
            if bound.shape != (2, 2) or not np.all(np.isfinite(bound)):
                raise InputError("the mass ratio must be a finite 2 x 2 matrix")
            bound = 0.5 * (bound + bound.T)
        box = lag_bounds(data.k) if c.lag_bounds is None else tuple(map(float, c.lag_bounds))
        if not 0 < box[0] < box[1]:
            raise InputError(f"lag bounds must be 0 < lo < hi, got {list(box)}", "lag_bounds")
        q = data.transfer_matrix()
        scale = np.abs(q).max(axis=0)
        scale[scale == 0] = 1.0
        return cls(data.k, q, w[:, None, None] / scale[None], fixed, bound, box, c)

    def a_design(self) -> np.ndarray:
        """(n, 2, 2, 12): the columns of A0, A1, A2 (row-major) in Eq. (18)."""
        ik = 1j * self.k
        G = np.zeros((self.k.size, 2, 2, 12), dtype=complex)
        for e in range(4):
            m, n = divmod(e, 2)
            G[:, m, n, e], G[:, m, n, 4 + e], G[:, m, n, 8 + e] = 1.0, ik, ik**2
        return G

    def solve(self, G: np.ndarray, solver: str = "numpy"
              ) -> tuple[np.ndarray, np.ndarray, bool]:
        """θ of min Σ |w (G θ − Q)|² with the constraints; also the weighted residual
        (real) and whether the mass bound is active."""
        p = G.shape[-1]
        w = self.weights[..., None]
        Gw = (G * w).reshape(-1, p)
        yw = (self.q * self.weights).reshape(-1)
        Gr = np.vstack([Gw.real, Gw.imag])
        yr = np.concatenate([yw.real, yw.imag])
        theta, active = _bounded_lstsq(Gr, yr, self.fixed, self.bound, solver)
        return theta, Gr @ theta - yr, active


def _bounded_lstsq(G: np.ndarray, y: np.ndarray, fixed: dict[int, float],
                   bound: np.ndarray | None, solver: str) -> tuple[np.ndarray, bool]:
    """min ‖G θ − y‖² over real θ with θ[i] = fixed[i] and, given ``bound``,
    sym(A2) ⪯ bound, A2 = θ[8:12] row by row. Returns θ and whether the bound is active.

    The unconstrained solution comes first (numpy lstsq); only when it breaks the bound is
    the constrained problem solved: by cvxpy + Clarabel (``solver="cvxpy"``), or by its
    exact solution on the boundary (``"numpy"``): there sym(A2) = bound − ρ v vᵀ with
    v = (cos φ, sin φ), ρ ≥ 0; with everything else eliminated by projection, ρ(φ) is
    closed-form and φ is a one-dimensional search.
    """
    p = G.shape[1]
    theta = np.zeros(p)
    for i, v in fixed.items():
        theta[i] = v
    free = [i for i in range(p) if i not in fixed]
    rhs = y - G @ theta
    Gf = G[:, free]
    x = np.linalg.lstsq(Gf, rhs, rcond=None)[0]
    theta[free] = x
    if bound is None or not _breaks_bound(theta, bound):
        return theta, False
    cols = [free.index(i) for i in _A2]
    if solver == "cvxpy":
        x = _bounded_cvxpy(Gf, rhs, cols, bound)
    elif solver == "numpy":
        x = _bounded_projection(Gf, rhs, cols, bound)
    else:
        raise InputError(f"solver must be cvxpy or numpy, got {solver!r}")
    theta[free] = x
    return theta, True


def _breaks_bound(theta: np.ndarray, bound: np.ndarray) -> bool:
    a2 = theta[list(_A2)].reshape(2, 2)
    gap = bound - 0.5 * (a2 + a2.T)
    return bool(np.linalg.eigvalsh(gap)[0] < -1e-12 * max(1.0, np.abs(bound).max()))


def _bounded_cvxpy(G: np.ndarray, y: np.ndarray, cols: list[int], bound: np.ndarray
                   ) -> np.ndarray:
    import cvxpy as cp

    x = cp.Variable(G.shape[1])
    hh, ha, ah, aa = (x[c] for c in cols)
    gap = cp.Variable((2, 2), PSD=True)  # bound − sym(A2) ⪰ 0: the LMI
    constraints = [gap[0, 0] == bound[0, 0] - hh, gap[1, 1] == bound[1, 1] - aa,
                   gap[0, 1] == bound[0, 1] - 0.5 * (ha + ah)]
    problem = cp.Problem(cp.Minimize(cp.sum_squares(G @ x - y)), constraints)
    if not solved(solve_convex(problem)):  # inaccurate or failed: the exact boundary solution
        return _bounded_projection(G, y, cols, bound)
    return np.asarray(x.value, dtype=float)


def _bounded_projection(G: np.ndarray, y: np.ndarray, cols: list[int], bound: np.ndarray
                        ) -> np.ndarray:
    from scipy.optimize import minimize_scalar

    # Every step below is a norm, a projection or a least-squares solve inside the span of
    # [G y]; on the triangle R of its QR they are the same numbers, with a dozen rows in
    # place of 8 per reduced frequency (this search was 3/4 of a bounded fit's time).
    R = np.linalg.qr(np.column_stack([G, y]), mode="r")
    G, y = R[:, :-1], R[:, -1]
    hh, ha, ah, aa = cols
    # unknowns: s = (A2_hh, (A2_hα + A2_αh)/2, A2_αα) bounded, d = (A2_hα − A2_αh)/2 free
    Gs = np.column_stack([G[:, hh], G[:, ha] + G[:, ah], G[:, aa]])
    others = [c for c in range(G.shape[1]) if c not in cols]
    Gt = np.column_stack([G[:, ha] - G[:, ah], G[:, others]])
    U, sv, _ = np.linalg.svd(Gt, full_matrices=False)
    U = U[:, sv > 1e-12 * sv[0]] if sv.size and sv[0] > 0 else U[:, :0]

    def perp(a: np.ndarray) -> np.ndarray:
        return a - U @ (U.T @ a)

    Gs_p = perp(Gs)
    corner = np.array([bound[0, 0], bound[0, 1], bound[1, 1]])
    a = Gs_p @ corner - perp(y)

    def on_boundary(phi: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        c, s = np.cos(phi), np.sin(phi)
        w = np.stack([c * c, c * s, s * s])           # v vᵀ as (hh, hα, αα)
        g = Gs_p @ w
        gg = np.einsum("ij,ij->j", g, g)
        rho = np.maximum(a @ g, 0.0) / np.where(gg > 0, gg, 1.0)
        cost = np.einsum("ij,ij->j", a[:, None] - rho * g, a[:, None] - rho * g)
        return cost, rho, w

    grid = np.linspace(0.0, np.pi, 181)[:-1]
    i = int(np.argmin(on_boundary(grid)[0]))
    step = grid[1] - grid[0]
    result = minimize_scalar(lambda f: float(on_boundary(np.array([f]))[0][0]),
                             bounds=(grid[i] - step, grid[i] + step), method="bounded",
                             options={"xatol": 1e-12})
    _, rho, w = on_boundary(np.array([result.x]))
    s = corner - rho[0] * w[:, 0]
    t = np.linalg.lstsq(Gt, y - Gs @ s, rcond=None)[0]
    x = np.zeros(G.shape[1])
    x[hh], x[ha], x[ah], x[aa] = s[0], s[1] + t[0], s[1] - t[0], s[2]
    x[others] = t[1:]
    return x


def _lag_factors(k: np.ndarray, lags: np.ndarray) -> np.ndarray:
    """(n, N): ik / (ik + R_j)."""
    ik = 1j * k[:, None]
    return ik / (ik + lags[None, :])


def _rfa(theta: np.ndarray, D: np.ndarray, E: np.ndarray, lags: np.ndarray,
         source: str) -> RationalFunctionApproximation:
    A = theta[:12].reshape(3, 2, 2)  # the basis column is (ik)², so A[2] is Eq. (18)'s A2
    return RationalFunctionApproximation(A[0], A[1], A[2], D, E, lags, source=source)


def _warnings(lags: np.ndarray, problem: _Problem, errors: dict[str, float],
              active: bool) -> tuple[str, ...]:
    out = []
    low, high = problem.box
    for i, r in enumerate(lags):
        for side, edge in (("lower", low), ("upper", high)):
            if abs(np.log(r / edge)) <= COINCIDENT:
                out.append(f"lag R{i + 1} = {r:.4g} sits at the {side} bound {edge:.4g} of "
                           "the search: the data do not determine it (try fewer lags, "
                           "weights or mass_term = false)")
    for i in range(lags.size):
        for j in range(i + 1, lags.size):
            if abs(lags[i] - lags[j]) <= COINCIDENT * max(lags[i], lags[j]):
                out.append(f"lags R{i + 1} = {lags[i]:.4g} and R{j + 1} = {lags[j]:.4g} "
                           "coincide: the fit has fewer independent lag states than asked")
    if active:
        out.append("the aerodynamic mass bound is active: A2 is limited to "
                   f"{1 - problem.constraints.mass_margin:g} of the section's mass "
                   "(mass_margin)")
    worst = max(errors, key=errors.get)
    if errors[worst] > problem.constraints.error_warning:
        out.append(f"the fit's largest error is {100 * errors[worst]:.3g} % (c_{worst}), "
                   f"above {100 * problem.constraints.error_warning:g} %")
    return tuple(out)


# --------------------------------------------------------------------------- Roger
def _roger_design(problem: _Problem, lags: np.ndarray) -> np.ndarray:
    N, factors = lags.size, _lag_factors(problem.k, lags)
    lag = np.zeros((problem.k.size, 2, 2, 4 * N), dtype=complex)
    for e in range(4):  # each element keeps its own lag coefficients
        m, n = divmod(e, 2)
        lag[:, m, n, e * N:(e + 1) * N] = factors
    return np.concatenate([problem.a_design(), lag], axis=3)


def _check_lags(lags: Sequence[float]) -> np.ndarray:
    values = np.asarray(lags, dtype=float)
    if values.ndim != 1 or values.size == 0 or not np.all(np.isfinite(values)) or \
            np.any(values <= 0):
        raise InputError(f"lag values must be a non-empty list of positive numbers, "
                         f"got {np.ravel(values).tolist()}", "lag_values")
    return values


@single_threaded_blas()  # thousands of small least-squares solves
def fit_roger(data: FlutterDerivatives, lags: Sequence[float],
              constraints: FitConstraints | None = None, solver: str = "cvxpy") -> RFAFit:
    """Roger's RFA with given lags: one linear least-squares problem.

    Parameters
    ----------
    data : FlutterDerivatives
    lags : sequence of float
        The lag values R_j (each element gets its own coefficient per lag).
    constraints : FitConstraints, optional
    solver : {"cvxpy", "numpy"}
        Solves the problem when the mass bound is active (see :func:`_bounded_lstsq`);
        otherwise numpy's least squares does.

    Examples
    --------
    >>> from ersa.rfa.theodorsen import flat_plate_derivatives
    >>> fit = fit_roger(flat_plate_derivatives(), [0.1, 0.4])
    >>> fit.max_rel_error < 0.03
    True
    """
    start = time.perf_counter()
    problem = _Problem.build(data, constraints or FitConstraints())
    lags = _check_lags(lags)
    if problem.constraints.lag_bounds is not None:  # bounds the user set hold for given lags
        low, high = problem.box
        outside = lags[(lags < low * (1 - 1e-12)) | (lags > high * (1 + 1e-12))]
        if outside.size:
            raise InputError(f"lag value(s) {outside.tolist()} outside the lag bounds "
                             f"{list(problem.box)}", "lag_bounds")
    N = lags.size
    theta, _, active = problem.solve(_roger_design(problem, lags), solver)
    coeff = theta[12:].reshape(2, 2, N).transpose(2, 0, 1)  # (N, 2, 2): A3, A4, …
    D = np.concatenate(list(coeff), axis=1)            # [A3 A4 …], 2 × 2N
    E = np.tile(np.eye(2), (N, 1))                      # [I; I; …], 2N × 2
    rfa = _rfa(theta, D, E, np.repeat(lags, 2), data.source)
    errors = fit_errors(rfa, data)
    return RFAFit(rfa, errors, max(errors.values()), "roger", time.perf_counter() - start,
                  1, {"roger_lags": lags.tolist(), "mass_bound_active": active},
                  _warnings(lags, problem, errors, active), data)


# --------------------------------------------------------------------------- minimum state
def _ms_design(problem: _Problem, lags: np.ndarray, E: np.ndarray) -> np.ndarray:
    """(n, 2, 2, 12 + 2N): A0, A1, A2, then D row by row (Q_mn ∋ Σ_j D_mj f_j E_jn)."""
    N, factors = lags.size, _lag_factors(problem.k, lags)
    lag = np.zeros((problem.k.size, 2, 2, 2 * N), dtype=complex)
    for m in range(2):
        lag[:, m, :, m * N:(m + 1) * N] = factors[:, None, :] * E.T[None, :, :]
    return np.concatenate([problem.a_design(), lag], axis=3)


def _directions(angles: np.ndarray) -> np.ndarray:
    """E's rows (cos φ_j, sin φ_j): a row's length and sign go into D's column."""
    return np.stack([np.cos(angles), np.sin(angles)], axis=1)


@single_threaded_blas()  # thousands of small least-squares solves
def fit_minimum_state(data: FlutterDerivatives, lags: int = 2,
                      constraints: FitConstraints | None = None, *, starts: int = 4,
                      seed: int = 0, lag_guess: Sequence[float] | None = None,
                      solver: str = "cvxpy",
                      progress: Callable[[str], None] | None = None) -> RFAFit:
    """Karpel's minimum-state RFA with N optimised lags (Eq. 18).

    Parameters
    ----------
    data : FlutterDerivatives
    lags : int
        N, the number of lag states.
    constraints : FitConstraints, optional
    starts : int
        Starting lag sets of the search (each with two sets of E directions); the best
        optimum is kept.
    seed : int
        Seed of the random starts (the first start is deterministic).
    lag_guess : sequence of float, optional
        A first start for R.
    solver : {"cvxpy", "numpy"}
        Solver of the final linear problem when the mass bound is active (cvxpy +
        Clarabel with the LMI); the search solves the same problems with numpy.
    progress : callable, optional
        Receives one line per start.

    Examples
    --------
    >>> from ersa.rfa.theodorsen import flat_plate_derivatives
    >>> fit = fit_minimum_state(flat_plate_derivatives(), 2)
    >>> fit.max_rel_error < 0.03
    True
    """
    from scipy.optimize import least_squares

    start_time = time.perf_counter()
    problem = _Problem.build(data, constraints or FitConstraints())
    N = int(lags)
    if N < 1:
        raise InputError("the number of lags must be at least 1")
    say = progress or (lambda _text: None)
    low, high = np.log(problem.box)
    inside = (low + 1e-9, high - 1e-9)
    k_scale = float(np.median(problem.k))
    rng = np.random.default_rng(seed)
    first = np.log(_check_lags(lag_guess)) if lag_guess is not None else \
        np.log(k_scale * np.geomspace(0.3, 2.0, N))
    guesses = [first] + [np.sort(np.log(k_scale) + rng.uniform(-2.5, 1.5, N))
                         for _ in range(max(0, starts - 1))]
    base = np.pi * (np.arange(N) + 0.5) / N
    count = [0]
    solved: dict[bytes, tuple[np.ndarray, bool]] = {}  # the optimum's θ is not solved again

    def residual(p: np.ndarray) -> np.ndarray:
        count[0] += 1
        theta, res, active = problem.solve(_ms_design(problem, np.exp(p[:N]),
                                                      _directions(p[N:])))
        solved[p.tobytes()] = (theta, active)
        return res

    lower = np.concatenate([np.full(N, low), np.full(N, -np.inf)])
    upper = np.concatenate([np.full(N, high), np.full(N, np.inf)])
    best = None
    for i, guess in enumerate(guesses):
        for angles in (base, base + np.pi / (2 * N)):
            p0 = np.concatenate([np.clip(guess, *inside), angles])
            result = least_squares(residual, p0, bounds=(lower, upper), method="trf",
                                   xtol=1e-14, ftol=1e-14, gtol=1e-14,
                                   max_nfev=100 * (2 * N + 1))
            if best is None or result.cost < best.cost:
                best = result
        say(f"start {i + 1}/{len(guesses)}: best lags so far "
            f"{np.round(np.sort(np.exp(best.x[:N])), 4).tolist()}, cost {2 * best.cost:.3e}")
    order = np.argsort(best.x[:N])
    best_lags, E = np.exp(best.x[:N][order]), _directions(best.x[N:][order])
    if best.x.tobytes() not in solved:
        residual(best.x)
    theta, active = solved[best.x.tobytes()]
    theta = np.concatenate([theta[:12], theta[12:].reshape(2, N)[:, order].ravel()])
    final = "numpy"
    if active and solver != "numpy":  # the constrained problem, posed as an LMI
        try:
            theta, _, active = problem.solve(_ms_design(problem, best_lags, E), solver)
            final = "clarabel"
        except Exception as exc:  # noqa: BLE001 - the search's exact solution stands
            final = f"numpy (clarabel failed: {exc})"
    rfa = _rfa(theta, theta[12:].reshape(2, N), E, best_lags, data.source)
    errors = fit_errors(rfa, data)
    return RFAFit(rfa, errors, max(errors.values()), "minimum-state",
                  time.perf_counter() - start_time, count[0],
                  {"final_solver": final, "starts": 2 * len(guesses),
                   "mass_bound_active": active},
                  _warnings(best_lags, problem, errors, active), data)


MAX_STARTS = 100
"""Most starts of the minimum-state search (each is a Nelder–Mead run)."""
MAX_FIT_POINTS = 2000
"""Most reduced frequencies a fit accepts (measured sets hold tens): the search's cost grows
with every point, and 20 000 rows take minutes."""


def _check_fit_inputs(data: FlutterDerivatives, lags, method: str, options: dict) -> None:
    """Refuse, before any work, what would run for hours or be dropped silently."""
    if data.k.size > MAX_FIT_POINTS:
        raise InputError(f"{data.source or 'the data'}: {data.k.size} rows of derivatives; "
                         f"the limit of a fit is {MAX_FIT_POINTS} rows", "data")
    if np.isscalar(lags) and not (1 <= lags <= MAX_LAGS and lags == int(lags)):
        raise InputError(f"the number of lags must be a whole number from 1 to {MAX_LAGS}, "
                         f"got {lags}", "lags")
    accepted = set(inspect.signature(fit_minimum_state).parameters) - {
        "data", "lags", "constraints"} if method == "minimum-state" else set()
    unknown = sorted(set(options) - accepted)
    if unknown:
        raise InputError(f"unknown option(s) of the {method} fit: {', '.join(unknown)}"
                         + (f" (accepted: {', '.join(sorted(accepted))})" if accepted else ""))
    starts = options.get("starts", 1)
    if isinstance(starts, bool) or not isinstance(starts, int | np.integer) \
            or not 1 <= starts <= MAX_STARTS:
        raise InputError(f"the number of starts must be a whole number from 1 to {MAX_STARTS}, "
                         f"got {starts!r}", "starts")


@single_threaded_blas()  # thousands of small least-squares solves
def fit_rfa(data: FlutterDerivatives, lags: int | Sequence[float] = 2,
            method: str = "minimum-state", constraints: FitConstraints | None = None,
            **options) -> RFAFit:
    """Fit an RFA by ``method`` ``"minimum-state"`` (N = ``lags``) or ``"roger"``.

    Parameters
    ----------
    data : FlutterDerivatives
    lags : int or sequence of float
        N; for Roger's method also the lag values themselves (given a count, they are
        optimised by Nelder–Mead over their logarithms inside the lag box,
        ``constraints.lag_bounds`` or :func:`lag_bounds`, at least
        :data:`ROGER_SEPARATION` apart), for the minimum-state method a first guess.
    method : {"minimum-state", "roger"}
    constraints : FitConstraints, optional
    **options
        Passed to :func:`fit_minimum_state` (``starts``, ``seed``, ``solver``, …).

    Examples
    --------
    >>> from ersa.rfa.theodorsen import flat_plate_derivatives
    >>> fit_rfa(flat_plate_derivatives(), 2).warnings
    ()
    """
    _check_fit_inputs(data, lags, method, options)
    if not np.isscalar(lags):
        _check_lags(lags)
    if method == "minimum-state":
        if not np.isscalar(lags):
            return fit_minimum_state(data, len(lags), constraints, lag_guess=lags, **options)
        return fit_minimum_state(data, int(lags), constraints, **options)
    if method == "roger":
        if not np.isscalar(lags):
            return fit_roger(data, lags, constraints)
        return _roger_search(data, int(lags), constraints)
    raise InputError(f"method must be minimum-state or roger, got {method!r}")


ROGER_SEPARATION = 1.2
"""Least ratio between two of Roger's searched lags: nearer lags make a near-double pole
whose coefficients grow without bound and cancel."""


def _roger_search(data: FlutterDerivatives, lags: int,
                  constraints: FitConstraints | None) -> RFAFit:
    """Roger's fit with N lags chosen by Nelder–Mead over log R inside the lag box
    (``constraints.lag_bounds``, by default :func:`lag_bounds`), kept
    :data:`ROGER_SEPARATION` apart."""
    from scipy.optimize import minimize

    start = time.perf_counter()
    box = _Problem.build(data, constraints or FitConstraints()).box
    low, high = np.log(box)
    apart = np.log(ROGER_SEPARATION)
    if lags > 1 and (lags - 1) * apart >= high - low:
        raise InputError(f"the lag bounds {list(box)} leave no room for {lags} lags "
                         f"{ROGER_SEPARATION:g} times apart: widen them or use fewer lags",
                         "lag_bounds")

    def cost(log_lags: np.ndarray) -> float:
        ordered = np.sort(log_lags)
        crowded = np.maximum(apart - np.diff(ordered), 0.0).sum()
        if crowded > 0:  # outside the feasible set: a penalty rising away from it
            return 1e3 * (1.0 + crowded)
        return fit_roger(data, np.exp(ordered), constraints, "numpy").max_rel_error

    k_scale = float(np.median(data.k))
    guess = np.log(k_scale * np.geomspace(0.3, 2.0, lags))
    if guess[-1] - guess[0] < (lags - 1) * apart:
        guess = guess[0] + apart * np.arange(lags)
    guess = np.clip(guess, low, high)
    if lags > 1 and np.diff(guess).min() < apart:  # pushed together at a bound
        guess = np.linspace(low, high, lags + 2)[1:-1]
    result = minimize(cost, guess, method="Nelder-Mead", bounds=[(low, high)] * lags,
                      options={"xatol": 1e-4, "fatol": 1e-9})
    fit = fit_roger(data, np.exp(np.sort(np.clip(result.x, low, high))), constraints)
    return RFAFit(fit.rfa, fit.element_errors, fit.max_rel_error, "roger",
                  time.perf_counter() - start, result.nfev,
                  {**fit.details, "lag_box": list(box)}, fit.warnings, data)
