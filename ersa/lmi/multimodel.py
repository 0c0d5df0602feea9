"""Multi-model state-feedback synthesis by LMIs (cvxpy + Clarabel), in physical units.

For models ẋ = A_k x + B_k u (vertices × design speeds) and u = K_v x on the measured
states, with Lyapunov matrices P_k = Q_k⁻¹ and Y_v = K_v Q_m (docs/design.md):

* decay rate σ [1/s]:    He(A_k Q_k + B_k Y_v) + 2σ Q_k ≺ 0;
* damping ratio ζ_min:   the conic sector of half-angle θ = arccos ζ_min (Chilali & Gahinet
  1996, Thm 2.2), [[sin θ He(M), cos θ (M − Mᵀ)], [cos θ (Mᵀ − M), sin θ He(M)]] ≺ 0
  with M = A_k Q_k + B_k Y_v, He(M) = M + Mᵀ;
* initial states:        x0ᵀ Q_k⁻¹ x0 ≤ 1 for each corner x0 of the stated box, i.e.
  [[1, x0ᵀ], [x0, Q_k]] ⪰ 0: the box lies in each model's invariant ellipsoid
  E_k = {x : xᵀ Q_k⁻¹ x ≤ 1};
* input bound:           |u_i| ≤ √μ u_max,i on every E_k, i.e. [[w_i μ, Y_v,i], [·, Q_m]] ⪰ 0
  with w_i = (u_max,i / u_ref,i)²; μ is minimised, so μ ≤ 1 meets the bound;
* H2 (optional):         from the wind fluctuation w to z = (α, u ⊘ u_scale), on the
  scaled pair (κQ_k, κY), which keeps K: κ He(A Q_k + B Y) + B_w B_wᵀ ≺ 0,
  [[W, κ(C_z Q_k + D_z Y)], [·, κQ_k]] ⪰ 0, tr W ≤ γ². Without κ the H2 Lyapunov matrix
  would be the ellipsoid's, whose size the initial states fix (tr C_z Q C_zᵀ ≥ α0²); κ is
  taken from a logarithmic grid (the one with the least input peak).

**Measurements and the Lyapunov structure.** A gain on the measured states only (never
the aerodynamic lag states) is enforced by block-diagonal Q_k = diag(Q_m, Q_u,k) over
measured and unmeasured states and Y = [Y_v, 0]: then K = Y Q_k⁻¹ = [Y_v Q_m⁻¹, 0], the same
for every model because the measured block Q_m is common to all models (of a vertex). The
unmeasured block Q_u,k (the lag states, whose dynamics scale with the speed) is each
model's own: one Lyapunov matrix common over the speeds was tried and is infeasible on
stiff bridges whose design speeds span a factor of two. The conservatism that remains:
V_k = xᵀ Q_k⁻¹ x may not couple measured and unmeasured states, so a feasible K may be
missed. What is certified: the requirements above for the returned K at every design
model, each frozen at its speed and vertex (not under fast changes of speed, nor between
the design speeds and vertices, nor with a scheduled gain blended between vertices); the
poles are then checked independently (numpy, python-control) and the critical speed by
the flutter analyses.

Numerics: the LMIs are posed in balanced units, x = diag(d) x̃ and u = diag(u_ref) ũ from
:func:`ersa.numerics.balancing` (a balancing of [[|A|, |B|], [|C|, 0]], so that ERA's free
arm angles, whose columns of A are zero, are scaled by how the inputs act on them; a
balancing of A alone gave them units of 10¹²), and the gains are unscaled. In SI units the
same problems stopped at ``optimal_inaccurate`` on a deck of 14.5 t/m at 81 m/s. The input
limits enter only by the clipped weights of μ; whether they hold is decided on the
certified peaks. Only ``optimal`` is a solution (:func:`solve_sdp`), and a problem that
stops short is retried with more regularisation before it is reported.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import cvxpy as cp
import numpy as np

from ersa.errors import ErsaError, SynthesisInfeasible
from ersa.numerics import Scaling, balancing, find_root, solve_convex, solved, status_text

_EPS = 1e-7      # strictness margin of the LMIs (scaled units)
FEASIBLE = ("optimal",)
"""The solver statuses that are a solution (:func:`ersa.numerics.solved`)."""
# A little more static regularisation than Clarabel's default (1e-8): without it tight
# input bounds stop with "insufficient progress" a step from the optimum. The faer linear
# solver is about three times faster on these small dense SDPs than the default.
_CLARABEL = {"static_regularization_constant": 1e-7, "direct_solve_method": "faer"}
# the retry of a problem that stopped short: more regularisation, more iterations
_ATTEMPTS = (_CLARABEL, {**_CLARABEL, "static_regularization_constant": 1e-5,
                         "max_iter": 400})
_KAPPAS = tuple(np.logspace(-6, 2, 9))  # scales of the H2 Lyapunov matrix against Q


def solve_sdp(problem: cp.Problem) -> str:
    """Solve with Clarabel (:func:`ersa.numerics.solve_convex`); a status other than
    ``"optimal"`` is retried with more regularisation and iterations.

    The one feasibility rule of ersa's convex solves applies (:func:`ersa.numerics.solved`):
    ``"optimal_inaccurate"`` and a stopped solver are no solution, and no cvxpy warning
    reaches the user; the caller reports the status (:func:`ersa.numerics.status_text`).

    Returns
    -------
    str
        The status of the last attempt.
    """
    status = "not solved"
    for options in _ATTEMPTS:
        # a Clarabel build without faer (before 0.9) fails on the setting itself
        fallback = {k: v for k, v in options.items() if k != "direct_solve_method"}
        status = solve_convex(problem, options, fallback=fallback)
        if solved(status):
            break
    return status


@dataclass(frozen=True, eq=False)
class MultiModelResult:
    """Gains on the measurements (SI, one per vertex label) and the certificate."""

    gains: dict[Any, np.ndarray]        # vertex -> (m, p) gain on the measurements
    measurement_names: tuple[str, ...]
    state_names: tuple[str, ...]        # of Q
    Q: dict[Any, list]                  # per vertex: (model, state names, Q_k) physical
    mu: float                           # certified (peak |u_i| / u_max,i)² on E
    input_peaks: np.ndarray             # certified peak |u_i| on E [SI], worst vertex
    h2_bound: float | None
    status: str
    solve_seconds: float
    details: dict = field(default_factory=dict)

    def full_gain(self, vertex: Any, state_names: Sequence[str]) -> np.ndarray:
        """The gain on the states ``state_names`` (zero on unmeasured ones)."""
        K = np.zeros((self.gains[vertex].shape[0], len(state_names)))
        for j, name in enumerate(self.measurement_names):
            K[:, list(state_names).index(name)] = self.gains[vertex][:, j]
        return K


def _largest_feasible(feasible: Callable[[float], bool], good: float, bad: float,
                      xtol: float) -> float:
    """The feasible end of the narrowed bracket between a feasible ``good`` and an
    infeasible ``bad`` value (either order)."""
    lo, hi = sorted((good, bad))
    sign = {good: 1.0, bad: -1.0}
    result = find_root(lambda x: 1.0 if feasible(x) else -1.0, lo, hi, f_lo=sign[lo],
                       f_hi=sign[hi], xtol=xtol)
    return result.lo if result.f_lo > 0 else result.hi


def _he(M):
    return M + M.T


def _sym(M):
    return 0.5 * (M + M.T)


class _Problem:
    """The LMIs built once with the requirements as cvxpy Parameters (re-solved cheaply)."""

    def __init__(self, models: Sequence[Any], measured: Sequence[str], vertices: Sequence[Any],
                 u_max: np.ndarray, corners: Sequence[np.ndarray], h2: bool,
                 h2_outputs: np.ndarray | None, h2_scale: np.ndarray,
                 scaling: Scaling | None = None) -> None:
        names: list[str] = []
        for m in sorted(models, key=lambda m: -m.n_states):
            names += [n for n in m.state_names if n not in names]
        order = [n for n in names if n in measured] + [n for n in names if n not in measured]
        self.names, n_m = tuple(order), len(measured)
        self.measured_order = tuple(measured)
        idx = [[order.index(s) for s in m.state_names] for m in models]
        # states and inputs in balanced units (ersa.numerics.balancing); the input
        # limit enters by the weights w_i of μ, so a tiny or huge limit does not spoil the
        # conditioning
        typical = {}
        for x0 in corners:
            for k, name in enumerate(names):
                typical[name] = max(typical.get(name, 0.0), abs(float(x0[k])))
        self.scaling = scaling or balancing(models, typical)
        self.D = self.scaling.of(order)
        u_max = np.asarray(u_max, dtype=float)
        self.u_max = u_max
        self.u_ref = np.asarray(self.scaling.input, dtype=float)
        finite = np.isfinite(u_max)
        # normalised by the largest (μ is then of order one whatever the limits: a limit far
        # from the balanced unit spoilt the conditioning) and clipped; μ ≤ mu_within is the
        # limit, and whether it holds is decided on the certified peaks
        w = (np.where(finite, u_max, 1.0) / self.u_ref) ** 2
        self.mu_within = float(np.max(w[finite])) if finite.any() else 1.0
        self.weights = np.where(finite, np.clip(w / self.mu_within, 1e-6, 1.0),
                                1.0 if not finite.any() else 1e3)
        self.weight = cp.Parameter(len(u_max), pos=True, value=self.weights)
        self.sigma = cp.Parameter(nonneg=True)
        self.sin, self.cos = cp.Parameter(nonneg=True), cp.Parameter(nonneg=True)
        self.h2sq = cp.Parameter(nonneg=True)
        # the H2 LMIs use (κQ, κY): the same gain, a Lyapunov matrix of another scale than
        # the invariant ellipsoid's (which the initial states fix); κ is searched on a grid
        self.kappa = cp.Parameter(pos=True, value=1.0)
        self.h2t = cp.Variable(nonneg=True)
        self.has_h2 = h2
        Qm = cp.Variable((n_m, n_m), symmetric=True)
        m_in = len(self.u_ref)
        self.Y = {v: cp.Variable((m_in, n_m)) for v in vertices}
        self.mu = cp.Variable(nonneg=True)
        cons = [Qm >> _EPS * np.eye(n_m)]
        pole, h2_cons, self.Qk = [], [], []
        for m, ix in zip(models, idx, strict=True):
            p = np.argsort(ix)  # the model's states in the global order: measured first
            glob = [ix[i] for i in p]
            k, k_u = len(ix), len(ix) - n_m
            if k_u:  # the unmeasured block is the model's own (lag states differ by speed)
                Qu = cp.Variable((k_u, k_u), symmetric=True)
                cons.append(Qu >> _EPS * np.eye(k_u))
                Qk = cp.bmat([[Qm, np.zeros((n_m, k_u))], [np.zeros((k_u, n_m)), Qu]])
                Yk = cp.hstack([self.Y[m.vertex], np.zeros((m_in, k_u))])
            else:
                Qk, Yk = Qm, self.Y[m.vertex]
            self.Qk.append((m, glob, Qk))
            Dm = self.D[glob]
            A = m.A[np.ix_(p, p)] * (1 / Dm)[:, None] * Dm[None, :]
            B = m.B_u[p, :] * (1 / Dm)[:, None] * self.u_ref[None, :]
            M = A @ Qk + B @ Yk
            pole.append(_sym(_he(M) + 2 * self.sigma * Qk) << -_EPS * np.eye(k))
            sector = cp.bmat([[self.sin * _he(M), self.cos * (M - M.T)],
                              [self.cos * (M.T - M), self.sin * _he(M)]])
            pole.append(_sym(sector) << -_EPS * np.eye(2 * k))
            for x0 in corners:  # x0ᵀ Q_k⁻¹ x0 ≤ 1: the box lies in the model's ellipsoid
                xs = (x0[[names.index(order[g]) for g in glob]] / Dm)[:, None]
                cons.append(_sym(cp.bmat([[np.ones((1, 1)), xs.T], [xs, Qk]])) >> 0)
            if h2:
                Bw = m.B_w[p, :] / Dm[:, None]
                Cz = np.vstack([h2_outputs[:, glob] * Dm[None, :], np.zeros((m_in, k))])
                Dz = np.vstack([np.zeros((h2_outputs.shape[0], m_in)),
                                np.diag(self.u_ref / h2_scale)])
                W = cp.Variable((Cz.shape[0], Cz.shape[0]), symmetric=True)
                h2_cons.append(_sym(self.kappa * _he(A @ Qk + B @ Yk) + Bw @ Bw.T)
                               << -_EPS * np.eye(k))
                CQ = self.kappa * (Cz @ Qk + Dz @ Yk)
                block = cp.bmat([[W, CQ], [CQ.T, self.kappa * Qk]])
                h2_cons += [_sym(block) >> 0, cp.trace(W) <= self.h2t]
        n_positive = len(cons)
        for y in self.Y.values():  # u depends on the measured states only: Q_m
            for i in range(m_in):
                cons.append(_sym(cp.bmat([[cp.reshape(self.weight[i] * self.mu, (1, 1), order="F"),
                                           y[i:i + 1, :]], [y[i:i + 1, :].T, Qm]])) >> 0)
        self.Qm = Qm
        self.full = cp.Problem(cp.Minimize(self.mu), cons + pole + h2_cons + (
            [self.h2t <= self.h2sq] if h2 else []))
        within = [self.mu <= self.mu_within] if np.isfinite(u_max).any() else []
        self.h2_least = cp.Problem(cp.Minimize(self.h2t), cons + pole + h2_cons + within) \
            if h2 else None
        # the pole region alone: its LMIs are homogeneous in (Q, Y), so Q ≻ 0 is enough
        self.pole_only = cp.Problem(cp.Minimize(0), cons[:n_positive] + pole)
        self.n_measured = n_m

    def set(self, sigma: float, zeta: float, h2: float | None = None) -> None:
        self.sigma.value = sigma
        self.cos.value = zeta
        self.sin.value = math.sqrt(max(0.0, 1 - zeta**2))
        self.h2sq.value = 0.0 if h2 is None else h2**2

    @staticmethod
    def solve(problem: cp.Problem) -> str:
        return solve_sdp(problem)


def synthesize_multimodel(models: Sequence[Any], *, decay_rate: float = 0.0,
                          min_damping: float = 0.0, max_input: Sequence[float],
                          initial_states: Sequence[dict[str, float]],
                          scheduled: bool = False, h2_max: float | None = None,
                          h2_input_scale: Sequence[float] | None = None) -> MultiModelResult:
    """State feedback on the models' measurements meeting the requirements at every model.

    Parameters
    ----------
    models : sequence of LinearModel
        From :func:`ersa.design.design_models`, all with the same measurements.
    decay_rate : float
        σ [1/s]: every pole has Re λ ≤ −σ.
    min_damping : float
        ζ_min: every pole lies in the sector |Im λ| ≤ tan(arccos ζ_min) |Re λ|.
    max_input : sequence of float
        Bound of |u_i| [SI]; ``inf`` for none (the peak is then only minimised).
    initial_states : sequence of dict
        Corners of the box of initial states, by state name [rad, m, rad/s, m/s].
    scheduled : bool
        One gain per vertex (scheduled-state-feedback) instead of one for all models.
    h2_max : float, optional
        Bound of the H2 norm from the wind fluctuation w [m/s] to z = (α [rad],
        u_i / h2_input_scale_i).

    Returns
    -------
    MultiModelResult

    Raises
    ------
    SynthesisInfeasible
        Naming the requirement that fails and the best feasible value.
    """
    start = time.perf_counter()
    if not models:
        raise ErsaError("synthesize_multimodel: no design models")
    measured = models[0].measurement_names
    vertices = list(dict.fromkeys(m.vertex for m in models)) if scheduled else [None]
    if not scheduled:
        models = [_relabel(m) for m in models]
    if not 0.0 <= min_damping < 1.0 or decay_rate < 0:
        raise ErsaError("need 0 <= min_damping < 1 and decay_rate >= 0")
    u_max = np.asarray(max_input, dtype=float)
    names = max(models, key=lambda m: m.n_states).state_names
    corners = []
    for state in initial_states:
        unknown = set(state) - set(names)
        if unknown:
            raise ErsaError(f"initial state names {sorted(unknown)} are not design states "
                            f"({', '.join(names)})")
        corners.append(np.array([state.get(n, 0.0) for n in names]))
    h2_outputs = None
    if h2_max is not None:
        h2_outputs = np.zeros((1, len(names)))
        h2_outputs[0, names.index("alpha")] = 1.0
        h2_outputs = _reorder(h2_outputs, names, measured)
    h2_scale = np.asarray(h2_input_scale if h2_input_scale is not None
                          else np.full(len(u_max), np.inf), dtype=float)
    gains, Qs, status = {}, {}, []
    mu, peaks, h2_bound = 0.0, np.zeros(len(u_max)), None
    for vertex in vertices:  # one Lyapunov matrix per vertex, common over its models
        group = [m for m in models if m.vertex == vertex]
        lmi = _Problem(group, measured, [vertex], u_max, corners, h2_max is not None,
                       h2_outputs, h2_scale)
        K, Q, g_mu, g_peaks, g_h2, g_status = _solve_group(lmi, decay_rate, min_damping,
                                                            h2_max, u_max)
        gains[vertex], Qs[vertex] = K, Q
        mu, peaks = max(mu, g_mu), np.maximum(peaks, g_peaks)
        h2_bound = g_h2 if h2_bound is None else max(h2_bound, g_h2 or 0.0)
        status.append(g_status)
    details = {"sigma": decay_rate, "min_damping": min_damping, "u_ref": lmi.u_ref.tolist()}
    return MultiModelResult(gains, tuple(measured), lmi.names, Qs, mu, peaks, h2_bound,
                            ",".join(sorted(set(status))), time.perf_counter() - start,
                            details)


def _solve_group(lmi: _Problem, decay_rate: float, min_damping: float,
                 h2_max: float | None, u_max: np.ndarray):
    """Solve one vertex's LMIs; raise :class:`SynthesisInfeasible` with a diagnosis."""
    lmi.set(decay_rate, min_damping, h2_max)
    if lmi.has_h2:  # the κ of the grid with the least input peak
        found = []
        for kappa in _KAPPAS:
            lmi.kappa.value = kappa
            if solved(lmi.solve(lmi.full)):
                found.append((float(lmi.mu.value), kappa))
        lmi.kappa.value = min(found)[1] if found else 1.0
    status = lmi.solve(lmi.full)
    if not solved(status) and not np.all(lmi.weights == 1.0):
        # the same LMIs with unit weights: whether the peaks meet the limits is judged below
        lmi.weight.value = np.ones(len(lmi.weights))
        status = lmi.solve(lmi.full)
        lmi.weight.value = lmi.weights
    if not solved(status):
        _diagnose(lmi, decay_rate, min_damping, h2_max, status)
    limited = np.isfinite(u_max)
    K, peaks = _gain(lmi)
    mu = _input_ratio(peaks, u_max) ** 2
    if limited.any() and mu > 1.0 + 1e-6 and lmi.has_h2:
        _h2_infeasible(lmi, h2_max)  # the H2 bound costs more input than allowed
    if limited.any() and mu > 1.0 + 1e-6:
        def within(z: float) -> bool:
            lmi.set(decay_rate, z, h2_max)
            return solved(lmi.solve(lmi.full)) and \
                _input_ratio(_gain(lmi)[1], u_max) <= 1.0 + 1e-6
        best = _largest_feasible(within, 0.0, min_damping, 1e-3) \
            if min_damping > 0 and within(0.0) else None
        extra = "" if best is None else (f"; within the input bound the largest minimum "
                                         f"damping ratio is about {best:.3g}")
        raise SynthesisInfeasible(
            "max_input", float(np.max(u_max[limited])),
            float(np.sqrt(mu) * np.max(u_max[limited])),
            "the least input bound that holds on the box of initial states" + extra,
            proven=False)
    Q = [(m.label, tuple(lmi.names[g] for g in glob),
          lmi.D[glob][:, None] * _sym(np.asarray(Qk.value)) * lmi.D[glob][None, :])
         for m, glob, Qk in lmi.Qk]
    h2 = None if not lmi.has_h2 else float(math.sqrt(max(float(lmi.h2t.value), 0.0)))
    return K, Q, mu, peaks, h2, status


def _gain(lmi: _Problem) -> tuple[np.ndarray, np.ndarray]:
    """The solved gain K [SI] on the measurements (in their order) and the certified peak
    |u_i| [SI] on the invariant ellipsoid."""
    n_m = lmi.n_measured
    Qm = _sym(np.asarray(lmi.Qm.value, dtype=float))
    (Y,) = lmi.Y.values()
    K = (lmi.u_ref[:, None] * (np.asarray(Y.value) @ np.linalg.inv(Qm))) / lmi.D[None, :n_m]
    pick = [lmi.names.index(m) for m in lmi.measured_order]  # measured come first
    K = K[:, pick]
    Qm_phys = (lmi.D[:n_m, None] * Qm * lmi.D[None, :n_m])[np.ix_(pick, pick)]
    return K, np.sqrt(np.einsum("ij,jk,ik->i", K, Qm_phys, K))


def _input_ratio(peaks: np.ndarray, u_max: np.ndarray) -> float:
    """max_i peak_i / u_max,i over the bounded inputs (0 when none is bounded)."""
    finite = np.isfinite(u_max)
    return float(np.max(peaks[finite] / u_max[finite])) if finite.any() else 0.0


def _reorder(h2_outputs, names, measured):
    if h2_outputs is None:
        return None
    order = [n for n in names if n in measured] + [n for n in names if n not in measured]
    return h2_outputs[:, [list(names).index(n) for n in order]]


def _relabel(model):
    import dataclasses

    return dataclasses.replace(model, vertex=None)


def _h2_infeasible(lmi: _Problem, h2_max: float) -> None:
    """Raise for the H2 bound, with the least certified one (over the κ grid)."""
    least = []
    for kappa in _KAPPAS:
        lmi.kappa.value = kappa
        if solved(lmi.solve(lmi.h2_least)):
            least.append(math.sqrt(max(float(lmi.h2t.value), 0.0)))
    raise SynthesisInfeasible("h2_max", h2_max, min(least) if least else None,
                              "the least certified H2 bound with this pole region and "
                              "input bound is given")


def _diagnose(lmi: _Problem, sigma: float, zeta: float, h2_max: float | None,
              status: str) -> None:
    """Raise :class:`SynthesisInfeasible` for the first requirement that fails."""
    lmi.set(sigma, zeta, h2_max)
    pole_ok = solved(lmi.solve(lmi.pole_only))
    if pole_ok and h2_max is not None:
        _h2_infeasible(lmi, h2_max)
    if pole_ok and np.isfinite(lmi.u_max).any():
        # the pole region alone holds: the input bound fails. With unit weights the least
        # certified peak is found without the bound's own (possibly extreme) scale.
        lmi.weight.value = np.ones(len(lmi.u_max))
        if solved(lmi.solve(lmi.full)):
            least = float(np.max(np.sqrt(lmi.mu.value) * lmi.u_ref))
            finite = lmi.u_max[np.isfinite(lmi.u_max)]
            raise SynthesisInfeasible("max_input", float(np.max(finite)), least,
                                      "the least input bound that holds on the box of "
                                      "initial states")
    if pole_ok:
        raise SynthesisInfeasible("pole region", zeta, None,
                                  f"{status_text(status)}, although the "
                                  "pole region alone is feasible: relax a requirement "
                                  "slightly")

    def pole(s: float, z: float) -> bool:
        lmi.set(s, z, h2_max)
        return solved(lmi.solve(lmi.pole_only))
    if zeta > 0 and pole(sigma, 0.0):
        best = _largest_feasible(lambda z: pole(sigma, z), 0.0, zeta, 1e-3)
        raise SynthesisInfeasible("min_damping", zeta, best,
                                  f"the pole region at decay rate {sigma:g} 1/s")
    if sigma > 0 and pole(0.0, 0.0):
        best = _largest_feasible(lambda s: pole(s, 0.0), 0.0, sigma, 1e-4)
        raise SynthesisInfeasible("decay_rate", sigma, best, "with no damping requirement")
    solver = "" if status in ("infeasible", "infeasible_inaccurate") else \
        f"; the solver: {status_text(status)}"
    raise SynthesisInfeasible("stability", 0.0, None,
                              "no gain on these measurements is certified stable at every "
                              "design model: lower the target or design speeds, or measure "
                              "more signals" + solver)
