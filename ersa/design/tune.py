"""The one tuner of controller structures (``ersa design --method tune``; docs/design.md,
"Tuning").

:func:`design_tune` needs no start: a multi-start nonsmooth search (seeded random and
structured starts: zero gain, the current controller, the LMI design) minimises the
violation of the damping and decay requirements by BFGS with eigenvalue sensitivities
(:func:`violation`, :func:`bfgs`), then the objective (``max-speed``, ``min-energy``: the H2
proxy of J9, ``min-input``) under the requirements and the scenario's input, stroke and
drift bounds. :func:`restarted_search` is the derivative-free search of the nonlinear
boundary stage (:mod:`ersa.design.nonlinear`). :func:`tune_controller` refines a
stabilising start locally by IPOPT, as follows.

The parameters are the free numbers of any controller structure (:class:`Structure`): a
(scheduled) state-feedback gain on chosen measurements, the RMD rate gain, the MEMD P and
D gains, ERA's K1 and K2. For every design model (design speeds × vertices,
:func:`ersa.design.design_models`) the closed loop is A + B_u K_x(θ), where K_x is the
Jacobian of the damper's own control law at the model's operating point, a CasADi
expression of θ, so nothing is retyped per device and every derivative is exact.

Requirements, each a smooth constraint of the NLP (docs/design.md, "Tuning"):

- **Damping.** Every closed-loop eigenpair (λ, v) of every model is carried as NLP
  variables with (A(θ) − λI) v = 0 and the normalisation v₀ᴴ v = 1 (v₀ its eigenvector at
  the start, from numpy). A complex pair is tracked once, λ = σ + iω, and its damping
  ratio ζ = −σ/|λ| ≥ ζ_min reads σ + ζ_min √(σ² + ω²) ≤ 0; every pole has σ ≤ −ε.
  IPOPT starts at the start's eigenpairs, so each variable follows one pole
  continuously, and the tracked poles keep a small distance (:data:`SEPARATION`) so that
  no two slide onto one pole. This is exact (no Lyapunov surrogate and no conservatism)
  and cheap for the small matrices of a deck with dampers. It cannot follow a real pair
  that meets and leaves the axis; the requirements are therefore judged on numpy's
  poles of the solution (:attr:`TuneResult.poles`), with up to :data:`RESTARTS` solves
  from the solution when one fails, and the result says whether the variables agree.
- **H2 under turbulence.** The covariance P of the loop in series with the wind's shaping
  filter (:mod:`ersa.design.h2`) is an NLP variable with the Lyapunov equation
  A_a P + P A_aᵀ + B_a B_aᵀ = 0 as equality constraints (scaled by the start's P), giving
  σ_α (J3) and the RMS of each input (σ_u, the J9/J10 proxy of a stationary response);
  the reported values are scipy's at the solution.
- **Bounds** on the parameters, as multiples of the start's (θ = p / |p₀|).

Objectives: ``"effort"`` minimises the mean of (σ_u / σ_u,start)² over the models with air
for the required damping; ``"damping"`` maximises the smallest damping ratio t over all
poles and models (so the loop's critical speed rises), under the input-RMS budget.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import lru_cache

import casadi as ca
import numpy as np
from scipy import linalg

from ersa.controllers import GainScheduled
from ersa.design.h2 import ShapingFilter, Turbulence, fit_shaping_filter
from ersa.design.model import LinearModel
from ersa.design.parameters import GainParameters, gain_parameters, linear_combination
from ersa.errors import ErsaError, raise_if_interrupted
from ersa.models.coordinates import Coordinates
from ersa.models.deck import DECK_COORDINATES

SEPARATION = 1e-5
"""Tracked poles of one model stay this far apart (relative to |λ|, or half their start
distance if less), so that no pole is lost to a neighbour's variable. Small, since it
also forbids a design where two poles meet."""

RMS_TOLERANCE = 1e-3
"""Relative excess of an RMS bound still counted as met: scipy's value at the solution may
differ from the NLP's covariance variables by IPOPT's tolerance."""

RESTARTS = 3
"""Most re-solves from the solution when the tracked poles lost numpy's."""

IPOPT_OPTIONS = {"ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": False,
                 "ipopt.tol": 1e-8, "ipopt.acceptable_tol": 1e-6,
                 "ipopt.mu_strategy": "adaptive"}
"""IPOPT quiet (nothing on stdout). The adaptive barrier: with the monotone default, ERA's
three-speed tuning of tests/test_tune.py failed its restoration on one CPU and ended at
IPOPT's acceptable level with every requirement slack (effort 0.538 of the start's); the
adaptive one reaches the optimum, 0.530 with ζ = 0.03 active."""


@dataclass(frozen=True)
class TuneSettings:
    """Requirements and objective of a tuning (the one source of their defaults).

    Parameters
    ----------
    objective : {"effort", "damping"}
        Minimise the input RMS for the required damping, or maximise the smallest damping
        ratio under the input budget.
    min_damping : float
        ζ_min, the least damping ratio of every closed-loop pole at every design model.
    min_decay : float
        ε [1/s]: every pole must satisfy σ ≤ −ε (the least decay rate).
    turbulence_intensity : float
        Tu of the H2 figures, at each model's own speed [-].
    spectrum : str
        Wind spectrum of the H2 figures.
    max_alpha_rms : float, optional
        Bound of σ_α [rad] at every model with air.
    max_input_rms : float or sequence, optional
        Bound of σ_u of each input, in its SI unit, at every model with air.
    gain_bound : float
        |p_k| ≤ gain_bound · |p_k,start|.
    max_iter : int
        IPOPT's iteration limit.
    h2_speeds : tuple of float, optional
        Speeds [m/s] of the models whose H2 figures (the effort objective, the RMS bounds)
        count, e.g. the service speed of a scenario; every model with air by default.
        The damping requirement holds at every model regardless.
    """

    objective: str = "effort"
    min_damping: float = 0.02
    min_decay: float = 1e-3
    turbulence_intensity: float = 0.05
    spectrum: str = "davenport"
    max_alpha_rms: float | None = None
    max_input_rms: float | tuple[float, ...] | None = None  # inf entries: no bound
    gain_bound: float = 10.0
    max_iter: int = 500
    h2_speeds: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        if self.objective not in ("effort", "damping"):
            raise ErsaError(f"objective must be effort or damping, got {self.objective!r}")
        if not (0 <= self.min_damping < 1):
            raise ErsaError(f"min_damping must lie in [0, 1), got {self.min_damping:g}")
        if not self.gain_bound > 0:
            raise ErsaError(f"gain_bound must be positive, got {self.gain_bound:g}")
        if self.objective == "damping" and self.max_input_rms is None:
            raise ErsaError("the damping objective needs an input budget (max_input_rms)")


# ------------------------------------------------------------------- structures
@dataclass(frozen=True, eq=False)
class Structure:
    """A controller structure on a damper: parameters p ↔ controller, and K_x(p).

    Attributes
    ----------
    parameters : GainParameters
        Names, start values and the map back to a controller description.
    gains : casadi.Function
        ``gains(p) -> K_x`` per operating point: the Jacobian of the damper's control law
        with respect to (q, q̇) at that point (one output per point in ``points``).
    points : tuple of dict
        The operating points (coordinate values) of ``gains``' outputs.
    signals : tuple of str
        The names of K_x's columns: coordinates then their rates.
    """

    parameters: GainParameters
    gains: ca.Function
    points: tuple[dict, ...]
    signals: tuple[str, ...]

    def gain_for(self, model: LinearModel, p) -> ca.SX | np.ndarray:
        """K_x on the model's states (zero columns on the lag states)."""
        k = [i for i, point in enumerate(self.points) if point == model.operating_point]
        if not k:
            raise ErsaError(f"no operating point {model.operating_point} in the structure")
        K = self.gains(p)[k[0]] if len(self.points) > 1 else self.gains(p)
        columns = []
        for name in model.state_names:
            if name in self.signals:
                columns.append(K[:, self.signals.index(name)])
            else:
                columns.append(ca.DM.zeros(K.shape[0], 1) if isinstance(K, ca.DM)
                               else ca.SX.zeros(K.shape[0], 1))
        return ca.horzcat(*columns)


def structure(damper, section, controller=None, points: Sequence[dict] | None = None
              ) -> Structure:
    """The structure of ``controller`` (the damper's own by default) on ``damper``.

    Parameters
    ----------
    damper : Damper
    section : Section
    controller : optional
        A native or general controller; its non-zero numbers are the parameters and their
        values the start.
    points : sequence of dict, optional
        Operating points; the damper's own (:meth:`Damper.operating_points`) by default.

    Examples
    --------
    >>> import ersa
    >>> config = ersa.load_config(ersa.example_path())
    >>> s = structure(config.dampers["rmd"], config.section)
    >>> # M_c = gain I_c α̇ with I_c = ½ m_c r_c² = 2848 kg m²/m
    >>> s.parameters.names, round(float(s.gains(130.0)[0, s.signals.index("alpha_dot")]))
    (('gain',), 370240)
    """
    controller = damper.controller if controller is None else controller
    if controller is None:
        raise ErsaError(f"{damper.name}: tuning starts from a controller (the current one "
                        "or an LMI design)")
    parameters = gain_parameters(controller)
    p = ca.SX.sym("p", parameters.start.size)
    if isinstance(controller, GainScheduled):  # Eq. (12) in its SI scheduled form
        symbolic = linear_combination(
            lambda x: damper.scheduled_form(parameters.build(x), section),
            parameters.start.size, [p[k] for k in range(p.numel())])
    else:
        symbolic = parameters.build([p[k] for k in range(p.numel())])
    law_damper = dataclasses.replace(damper, controller=symbolic)
    q = Coordinates(DECK_COORDINATES + tuple(damper.coordinates))
    law = law_damper.control_law(q, section)
    x = ca.vertcat(q.q, q.qdot)
    signals = tuple(q.names) + tuple(f"{n}_dot" for n in q.names)
    points = tuple(dict(pt) for pt in (points if points is not None else
                                       [pt for _, pt in damper.operating_points()]))
    outputs = []
    for point in points:
        at = ca.DM([point.get(n, 0.0) for n in q.names] + [0.0] * len(q.names))
        outputs.append(ca.substitute(ca.jacobian(law, x), x, at))
    return Structure(parameters, ca.Function("structure_gains", [p], outputs), points, signals)


# ------------------------------------------------------------------- the NLP
@lru_cache(maxsize=32)
def _shaping(speed: float, tu: float, spectrum: str) -> ShapingFilter:
    return fit_shaping_filter(Turbulence(speed, tu, spectrum))


def _loop_covariance(A: np.ndarray, B_w: np.ndarray, shaping: ShapingFilter) -> np.ndarray:
    """P of the stable loop A in series with the shaping filter (scipy's Lyapunov), the
    loop's states first."""
    n, nf = A.shape[0], shaping.A.shape[0]
    Aa = np.block([[A, B_w @ shaping.C], [np.zeros((nf, n)), shaping.A]])
    Ba = np.vstack([np.zeros((n, 1)), shaping.B])
    return linalg.solve_continuous_lyapunov(Aa, -Ba @ Ba.T)


@dataclass(frozen=True, eq=False)
class Constraint:
    """One requirement at the solution."""

    name: str
    model: str
    value: float
    bound: float
    kind: str       # "upper" or "lower"
    active: bool

    @property
    def met(self) -> bool:
        """The requirement holds, to IPOPT's tolerance (1e-4 relative, as ``active``)."""
        slack = 1e-4 * max(abs(self.bound), 1e-2)
        return bool(self.value >= self.bound - slack if self.kind == "lower"
                    else self.value <= self.bound + slack)

    def summary(self) -> dict:
        return {"name": self.name, "model": self.model, "value": self.value,
                "bound": self.bound, "kind": self.kind, "active": self.active,
                "met": self.met}


@dataclass(frozen=True, eq=False)
class TuneResult:
    """The tuned controller, the solver's status and the verified requirements.

    Attributes
    ----------
    controller : object
        The controller description (same type as the start's).
    parameters : numpy.ndarray
        p at the solution.
    status : str
        IPOPT's return status.
    success : bool
        IPOPT succeeded and every requirement holds at numpy's poles and at scipy's RMS
        values (these within :data:`RMS_TOLERANCE`).
    objective : float
    constraints : tuple of Constraint
        Each requirement at each model, with value, bound and active flag.
    poles : list of numpy.ndarray
        The closed-loop poles of every model by numpy.
    min_damping : list of float
        Per model, the least damping ratio of numpy's poles.
    tracked_agree : bool
        The NLP's eigenvalue variables equal numpy's poles (no pole was lost). False when
        two real poles met and left the axis (their variables then stop at a spurious
        point); the requirements are judged on numpy's poles either way.
    """

    controller: object
    parameters: np.ndarray
    status: str
    success: bool
    objective: float
    constraints: tuple[Constraint, ...]
    poles: list
    min_damping: list
    tracked_agree: bool
    solve_seconds: float
    models: tuple[str, ...]

    def summary(self) -> dict:
        return {"controller": self.controller.to_table(), "status": self.status,
                "success": self.success, "objective": self.objective,
                "constraints": [c.summary() for c in self.constraints],
                "min_damping": dict(zip(self.models, self.min_damping, strict=True)),
                "tracked_poles_agree": self.tracked_agree,
                "solve_seconds": self.solve_seconds}


def damping_ratios(poles: np.ndarray) -> np.ndarray:
    """ζ = −Re λ / |λ| of each pole (1 for a pole at the origin's left on the axis).

    Examples
    --------
    >>> damping_ratios(np.array([-1.0 + 0j, -0.6 + 0.8j, 0.1j])).round(3).tolist()
    [1.0, 0.6, -0.0]
    """
    magnitude = np.abs(poles)
    return np.where(magnitude > 0, -poles.real / np.maximum(magnitude, 1e-300), 0.0)


def _eigen_variables(A0: np.ndarray) -> list[tuple[complex, np.ndarray, bool]]:
    """Start values of the tracked eigenpairs: [(λ, v, complex?)], conjugates once (the
    one with ω > 0); a real pole's eigenvector is made real."""
    values, vectors = np.linalg.eig(A0)
    pairs = []
    for lam, v in zip(values, vectors.T, strict=True):
        tiny = 1e-9 * max(1.0, abs(lam))
        if lam.imag < -tiny:
            continue
        if lam.imag > tiny:
            pairs.append((lam, v, True))
        else:
            v = np.real(v * np.exp(-1j * np.angle(v[np.argmax(np.abs(v))])))
            pairs.append((complex(lam.real, 0.0), v, False))
    return pairs


class _NLP:
    """Variables, start values, bounds and constraints of the tuning problem."""

    def __init__(self) -> None:
        self.x, self.x0, self.lbx, self.ubx = [], [], [], []
        self.g, self.lbg, self.ubg = [], [], []

    def variable(self, name: str, size: int, start, lower, upper) -> ca.SX:
        v = ca.SX.sym(name, size)
        self.x.append(v)
        self.x0 += list(np.broadcast_to(start, (size,)))
        self.lbx += list(np.broadcast_to(lower, (size,)))
        self.ubx += list(np.broadcast_to(upper, (size,)))
        return v

    def add(self, expr, lower: float, upper: float) -> None:
        self.g.append(expr)
        self.lbg += [lower] * expr.numel()
        self.ubg += [upper] * expr.numel()

    def eigenpairs(self, A: ca.SX, A_start: np.ndarray, zeta, decay: float) -> list:
        """Every pole of A as tracked variables with its damping constraint; returns
        [(σ, ω)]."""
        n = A_start.shape[0]
        poles, starts = [], []
        for lam, v, is_complex in _eigen_variables(A_start):
            v = v / np.linalg.norm(v)  # then v₀ᴴ v = 1 holds at the start
            sigma = self.variable("sigma", 1, lam.real, -ca.inf, ca.inf)
            if is_complex:
                omega = self.variable("omega", 1, lam.imag, 0.0, ca.inf)
                vr = self.variable("vr", n, v.real, -ca.inf, ca.inf)
                vi = self.variable("vi", n, v.imag, -ca.inf, ca.inf)
                # A v = λ v in real and imaginary parts, and v₀ᴴ v = 1
                self.add(ca.mtimes(A, vr) - sigma * vr + omega * vi, 0, 0)
                self.add(ca.mtimes(A, vi) - sigma * vi - omega * vr, 0, 0)
                self.add(ca.dot(ca.DM(v.real), vr) + ca.dot(ca.DM(v.imag), vi) - 1, 0, 0)
                self.add(ca.dot(ca.DM(v.real), vi) - ca.dot(ca.DM(v.imag), vr), 0, 0)
                # ζ = −σ/|λ| ≥ ζ_min and σ ≤ −ε
                self.add(sigma + zeta * ca.sqrt(sigma**2 + omega**2), -ca.inf, 0.0)
                self.add(sigma, -ca.inf, -decay)
            else:
                omega = ca.SX(0)
                vr = self.variable("vr", n, v.real, -ca.inf, ca.inf)
                self.add(ca.mtimes(A, vr) - sigma * vr, 0, 0)
                self.add(ca.dot(ca.DM(v.real), vr) - 1, 0, 0)
                self.add(sigma, -ca.inf, -decay)
            poles.append((sigma, omega))
            starts.append(lam)
        # no two variables may slide onto one pole (both would satisfy A v = λ v and leave
        # another pole free): they keep a small distance, or half their start distance
        # for a nearly double pole (e.g. of two identical arms)
        for j in range(len(poles)):
            for k in range(j):
                gap = min(SEPARATION * max(1.0, abs(starts[j])),
                          0.5 * abs(starts[j] - starts[k]))
                (sj, oj), (sk, ok) = poles[j], poles[k]
                self.add(((sj - sk) ** 2 + (oj - ok) ** 2) / gap**2, 1.0, ca.inf)
        return poles

    def covariance(self, A: ca.SX, A_start: np.ndarray, B_w: np.ndarray,
                   shaping: ShapingFilter) -> tuple[ca.SX, np.ndarray]:
        """P_xx of the loop in series with the filter, with A_a P + P A_aᵀ + B_a B_aᵀ = 0
        as constraints on P = D P̃ D (D from the start's P, so that P̃ ~ 1); returns
        (P_xx, the start's P_xx)."""
        n, nf = A_start.shape[0], shaping.A.shape[0]
        coupling = B_w @ shaping.C
        Ba = np.vstack([np.zeros((n, 1)), shaping.B])
        P0 = _loop_covariance(A_start, B_w, shaping)
        d = np.sqrt(np.maximum(np.diag(P0), 1e-300))
        iu = np.triu_indices(n + nf)
        # variances (the diagonal) cannot be negative: excludes the indefinite Lyapunov
        # solutions of unstable iterates
        lower = np.where(iu[0] == iu[1], 0.0, -np.inf)
        pv = self.variable("P", iu[0].size, (P0 / np.outer(d, d))[iu], lower, ca.inf)
        Pt = ca.SX.zeros(n + nf, n + nf)
        for k, (i, j) in enumerate(zip(*iu, strict=True)):
            Pt[i, j] = pv[k]
            Pt[j, i] = pv[k]
        Aa = ca.vertcat(ca.horzcat(A, ca.DM(coupling)),
                        ca.horzcat(ca.DM.zeros(nf, n), ca.DM(shaping.A)))
        At = ca.mtimes([ca.DM(np.diag(1 / d)), Aa, ca.DM(np.diag(d))])
        Bt = ca.DM(Ba / d[:, None])
        residual = ca.mtimes(At, Pt) + ca.mtimes(Pt, At.T) + ca.mtimes(Bt, Bt.T)
        self.add(ca.vertcat(*[residual[i, j] for i, j in zip(*iu, strict=True)]), 0, 0)
        P = ca.mtimes([ca.DM(np.diag(d)), Pt, ca.DM(np.diag(d))])
        return P[:n, :n], P0[:n, :n]

    def solve(self, f: ca.SX, max_iter: int):
        x, g = ca.vertcat(*self.x), ca.vertcat(*self.g)
        solver = ca.nlpsol("tune", "ipopt", {"x": x, "f": f, "g": g},
                           {**IPOPT_OPTIONS, "ipopt.max_iter": max_iter})
        solution = solver(x0=ca.DM(self.x0), lbx=ca.DM(self.lbx), ubx=ca.DM(self.ubx),
                          lbg=ca.DM(self.lbg), ubg=ca.DM(self.ubg))
        raise_if_interrupted()  # IPOPT stops at SIGINT/SIGTERM as if the user asked it to
        return x, solution, solver.stats()["return_status"]


def _tracked_agree(tracked, sigma: np.ndarray, omega: np.ndarray, poles: list,
                   rtol: float = 1e-4) -> bool:
    """Every tracked pole is one of numpy's, and every numpy pole (ω ≥ 0) is tracked: no
    two variables slid onto one pole. (Near-double poles agree only to about the square
    root of the solver's tolerance, hence ``rtol``.)"""
    for index, lam in enumerate(poles):
        mine = np.array([complex(s, o) for (i, _, _), s, o in zip(tracked, sigma, omega,
                                                                   strict=True) if i == index])
        both = np.concatenate([mine, mine.conj()])
        for a, b in ((mine, lam), (lam, both)):
            for value in a:
                if np.min(np.abs(b - value)) > rtol * max(1.0, abs(value)):
                    return False
    return True


def tune_controller(models: Sequence[LinearModel], settings: TuneSettings,
                    start: Structure) -> TuneResult:
    """Tune the parameters of ``start`` for ``settings`` over ``models``.

    Parameters
    ----------
    models : sequence of LinearModel
        The design models (:func:`ersa.design.design_models`).
    settings : TuneSettings
    start : Structure
        The controller structure and its start values (:func:`structure`); the start
        must stabilise every model, like the damper's current controller or an LMI
        design.

    Returns
    -------
    TuneResult

    Examples
    --------
    >>> import ersa
    >>> from ersa.design import design_models
    >>> config = ersa.load_config(ersa.example_path())
    >>> models = design_models(config, "rmd", speeds=[40.0], measurements=["alpha_dot"])
    >>> s = structure(config.dampers["rmd"], config.section)
    >>> result = tune_controller(models, TuneSettings(min_damping=0.05), s)
    >>> result.success, bool(min(result.min_damping) >= 0.05 - 1e-6)
    (True, True)
    """
    started = time.perf_counter()
    scale = np.abs(start.parameters.start)
    scale = np.where(scale > 0, scale, 1.0)
    result = _solve(models, settings, start, start.parameters.start, scale)
    reference = start.parameters.start
    for _ in range(RESTARTS):
        # a real pair that met and left the axis cannot be followed by its variables, so
        # a requirement may fail at numpy's poles: start again from the solution, with
        # numpy's poles there, and keep the better. An optimum IPOPT accepted only to its
        # acceptable tolerance is solved again too (one such, after a failed restoration,
        # had every requirement slack and the effort's gradient nonzero).
        if (result.success and result.status == "Solve_Succeeded") or \
                not np.all(np.isfinite(result.parameters)) or \
                max(np.max(lam.real) for lam in result.poles) >= 0:
            break
        # the effort stays relative to the first start's, so that a restart minimises the
        # same objective
        again = _solve(models, settings, start, result.parameters, scale, reference)
        if result.success:
            if again.success and again.objective <= result.objective:
                result = again
            break
        if not again.success and min(again.min_damping) <= min(result.min_damping):
            break
        result = again
    return dataclasses.replace(result, solve_seconds=time.perf_counter() - started)


def _solve(models: Sequence[LinearModel], settings: TuneSettings, start: Structure,
           p0: np.ndarray, scale: np.ndarray,
           reference: np.ndarray | None = None) -> TuneResult:
    """One NLP from parameters p0 (θ = p / scale); the effort is relative to the input
    variances at ``reference`` (default p0)."""
    nlp = _NLP()
    theta = nlp.variable("theta", p0.size, p0 / scale, -settings.gain_bound,
                         settings.gain_bound)
    p = theta * ca.DM(scale)
    t = None
    if settings.objective == "damping":  # from the start's least damping: feasible
        t0 = min(float(np.min(damping_ratios(np.linalg.eigvals(
            m.A + m.B_u @ np.array(start.gain_for(m, p0)))))) for m in models)
        t = nlp.variable("t", 1, [t0], -1.0, 1.0)
    tracked = []          # (model index, σ, ω)
    effort_terms = []
    rms_report = []       # (model index, name, expression, bound)
    for index, model in enumerate(models):
        K = start.gain_for(model, p)
        K0 = np.array(start.gain_for(model, p0))
        A_cl = ca.DM(model.A) + ca.mtimes(ca.DM(model.B_u), K)
        A_num = model.A + model.B_u @ K0
        if np.max(np.linalg.eigvals(A_num).real) >= 0:
            raise ErsaError(f"the start does not stabilise the design model at {model.label}; "
                            "start from a stabilising controller (e.g. an LMI design)")
        zeta = settings.min_damping if t is None else t
        tracked += [(index, *pole) for pole in
                    nlp.eigenpairs(A_cl, A_num, zeta, settings.min_decay)]
        if model.speed is None or model.speed <= 0 or (
                settings.h2_speeds is not None and not any(
                    abs(model.speed - v) < 1e-9 for v in settings.h2_speeds)):
            continue
        shaping = _shaping(float(model.speed), settings.turbulence_intensity,
                           settings.spectrum)
        Pxx, P0 = nlp.covariance(A_cl, A_num, model.B_w, shaping)
        ia = model.state_names.index("alpha")
        sigma_alpha = ca.sqrt(ca.fmax(Pxx[ia, ia], 0))  # reported; constrained squared
        if settings.max_alpha_rms is not None:
            nlp.add(Pxx[ia, ia] / settings.max_alpha_rms**2, -ca.inf, 1.0)
        rms_report.append((index, "alpha_rms", sigma_alpha, settings.max_alpha_rms))
        u_var = ca.diag(ca.mtimes([K, Pxx, K.T]))
        K_ref, P_ref = K0, P0
        if reference is not None:
            K_ref = np.array(start.gain_for(model, reference))
            n = model.A.shape[0]
            P_ref = _loop_covariance(model.A + model.B_u @ K_ref, model.B_w, shaping)[:n, :n]
        u0 = np.maximum(np.diag(K_ref @ P_ref @ K_ref.T), 1e-300)
        limits = settings.max_input_rms
        for j, name in enumerate(model.input_names):
            sigma_u = ca.sqrt(ca.fmax(u_var[j], 0))
            effort_terms.append(u_var[j] / u0[j])
            bound = None if limits is None else (
                float(limits) if np.isscalar(limits) else float(limits[j]))
            if bound is not None and math.isinf(bound):
                bound = None
            if bound is not None:
                nlp.add(u_var[j] / bound**2, -ca.inf, 1.0)
            rms_report.append((index, f"{name}_rms", sigma_u, bound))
    if settings.objective == "damping":
        f = -t
    elif effort_terms:
        f = sum(effort_terms) / len(effort_terms)
    else:  # no model with air: the smallest gains (relative to the start's)
        f = ca.sumsqr(theta) / p0.size
    x, solution, status = nlp.solve(f, settings.max_iter)
    xs = np.array(solution["x"]).ravel()
    p_opt = xs[:p0.size] * scale
    controller = start.parameters.build([float(v) for v in p_opt])
    # the verification: numpy's poles of every model at the solution
    poles, zmin = [], []
    for model in models:
        A = model.A + model.B_u @ np.array(start.gain_for(model, p_opt))
        lam = np.linalg.eigvals(A)
        poles.append(lam)
        zmin.append(float(np.min(damping_ratios(lam))))
    track = ca.Function("tracked", [x], [ca.vertcat(*[s for _, s, _ in tracked]),
                                         ca.vertcat(*[o for _, _, o in tracked])])(xs)
    agree = _tracked_agree(tracked, np.array(track[0]).ravel(), np.array(track[1]).ravel(),
                           poles)
    verified = verify_h2(models, settings, start, p_opt)
    report = _report(models, settings, rms_report, verified, zmin, poles)
    target = settings.min_damping if settings.objective == "effort" else -math.inf
    success = status in ("Solve_Succeeded", "Solved_To_Acceptable_Level") and \
        all(z >= target - 1e-6 for z in zmin) and \
        all(float(-np.max(lam.real)) >= settings.min_decay * (1 - 1e-4) for lam in poles) and \
        all(not (c.kind == "upper" and c.value > c.bound * (1 + RMS_TOLERANCE)) for c in report)
    return TuneResult(controller, p_opt, status, bool(success), float(solution["f"]),
                      tuple(report), poles, zmin, bool(agree), 0.0,
                      tuple(m.label for m in models))


def _report(models, settings, rms_report, verified, zmin, poles) -> list[Constraint]:
    """Each requirement at each model: value, bound and whether it is active (at its
    bound within 1e-4, relative). The values are the independent ones: numpy's poles
    and scipy's Lyapunov solution at the solution (not the NLP's own variables, which
    hold only to IPOPT's tolerance)."""
    out = []
    for index, model in enumerate(models):
        if settings.objective == "effort":
            bound = settings.min_damping
            out.append(Constraint("min_damping", model.label, zmin[index], bound, "lower",
                                  bool(zmin[index] <= bound + 1e-4 * max(bound, 1e-2))))
        decay = float(-np.max(poles[index].real))
        out.append(Constraint("min_decay", model.label, decay, settings.min_decay, "lower",
                              bool(decay <= settings.min_decay * (1 + 1e-4) + 1e-9)))
        for m_index, name, _, bound in rms_report:
            if m_index != index or bound is None:
                continue
            value = verified[index][name]
            out.append(Constraint(name, model.label, value, float(bound), "upper",
                                  bool(value >= bound * (1 - 1e-4))))
    return out


def verify_h2(models: Sequence[LinearModel], settings: TuneSettings, start: Structure,
              parameters: np.ndarray) -> list[dict]:
    """σ_α and σ_u of every model with air at ``parameters`` by scipy (an independent
    check of the NLP's Lyapunov variables)."""
    from ersa.design.h2 import h2_variance

    out = []
    for model in models:
        if model.speed is None or (settings.h2_speeds is not None and not any(
                abs(model.speed - v) < 1e-9 for v in settings.h2_speeds)):
            out.append({})
            continue
        K = np.array(start.gain_for(model, parameters))
        A = model.A + model.B_u @ K
        shaping = _shaping(float(model.speed), settings.turbulence_intensity,
                           settings.spectrum)
        ia = model.state_names.index("alpha")
        C = np.vstack([np.eye(model.n_states)[ia], K])
        try:
            var = h2_variance(A, model.B_w, C, shaping)
        except ErsaError:  # unstable: no stationary response
            var = np.full(C.shape[0], np.inf)
        out.append({"alpha_rms": float(np.sqrt(var[0])),
                    **{f"{n}_rms": float(np.sqrt(v))
                       for n, v in zip(model.input_names, var[1:], strict=True)}})
    return out




# ------------------------------------------------------------------ multi-start tuning
# The one tuner of ``ersa design --method tune`` (docs/design.md, "Tuning"): no start is
# needed. As HIFOO and MATLAB's systune/hinfstruct do, the requirement violation
#
#     phi(theta) = max over models and poles of max(Re l + sigma_min, Re l + zeta_min |l|)
#
# (nonsmooth: a max of eigenvalue functions; phi <= 0 is every damping and decay
# requirement met) is minimised by BFGS from seeded random and structured starts (zero
# gain, the current controller, the LMI design projected on the structure), with its
# gradient from the eigenvalue sensitivities dl/dtheta_k = w^H D_k v / w^H v (left and
# right eigenvectors). BFGS with a weak Wolfe line search is the method of Lewis and
# Overton for such functions. From every start that meets the requirements, the objective
# is minimised under them (exact penalty, the same BFGS): the H2 proxy of J9, the input
# RMS, or phi itself (max-speed), with the input, stroke and drift bounds of the
# verification scenario as constraints.

THETA_BOUND = 1e3
"""Largest |θ_k| of the search: θ_k = 1 moves the loop by the open loop's largest |λ|."""

PENALTY = 20.0
"""Weight of a violated requirement (relative) against the objective (exact penalty)."""

REFINED = 3
"""The best distinct starts that meet the requirements are refined on the objective."""

POWER_SAMPLES = 1500
"""Gaussian samples (fixed seed: a smooth function of the gains) of E|W_c|, the J9 proxy."""


class NoGainFound(ErsaError):
    """The tuner found no gain meeting the requirements from any of its starts. This is not
    a proof that none exists (only an LMI certificate proves infeasibility).

    ``kind`` names what no start met: ``"requirements"`` (the damping and decay of the
    poles) or ``"bounds"`` (the scenario's and the box's input, stroke and drift bounds)."""

    def __init__(self, message: str, kind: str = "requirements") -> None:
        super().__init__(message)
        self.kind = kind


RELAXED_DECAY_SHARE = 0.5
"""``relax_decay``: a design model's decay requirement is at most this share of the open
loop's slowest stable decay there (:func:`relaxed_decay`)."""


def relaxed_decay(A: np.ndarray, decay: float) -> float:
    """The decay requirement [1/s] of a design model whose default one no gain met:
    ``decay``, or :data:`RELAXED_DECAY_SHARE` × the decay of the open loop's slowest stable
    pole if that is less. Such a pole is often one the damper barely reaches (the real
    pole of an aerodynamic lag, fitted on a measured table: heave and the lag state at
    about 0 Hz), which keeps its open-loop decay under any gain within the input limit;
    the guards' rule (the open loop's own decay) with a margin, since the loop may slow
    it a little. ``decay`` where the open loop has no stable pole.

    Examples
    --------
    >>> relaxed_decay(np.diag([-0.0016, -0.5]), 0.02)
    0.0008
    >>> relaxed_decay(np.diag([-0.1, 0.3]), 0.02)
    0.02
    """
    lam = np.linalg.eigvals(A).real
    stable = lam[lam < 0]
    if not stable.size:
        return float(decay)
    return float(min(decay, RELAXED_DECAY_SHARE * -float(stable.max())))


@dataclass(frozen=True, eq=False)
class _Loop:
    """A design model's closed loop, linear in θ: A(θ) = A + Σ θ_k D_k, K(θ) = Σ θ_k G_k."""

    model: LinearModel
    D: np.ndarray  # (n_p, n, n)
    G: np.ndarray  # (n_p, m, n)

    def matrix(self, theta: np.ndarray) -> np.ndarray:
        return self.model.A + np.tensordot(theta, self.D, 1)

    def gain(self, theta: np.ndarray) -> np.ndarray:
        return np.tensordot(theta, self.G, 1)


def _loops(models: Sequence[LinearModel], struct: Structure, scale: np.ndarray) -> list[_Loop]:
    n_p = scale.size
    out = []
    for model in models:
        G = np.stack([np.array(struct.gain_for(model, np.eye(n_p)[k] * scale[k]))
                      for k in range(n_p)])
        out.append(_Loop(model, np.einsum("ij,kjl->kil", model.B_u, G), G))
    return out


def violation(loops: Sequence[_Loop], theta: np.ndarray, min_damping: float,
              decay_rate: float) -> tuple[float, np.ndarray]:
    """φ(θ) [1/s] and a (sub)gradient: the largest of Re λ + σ_min and Re λ + ζ_min |λ|
    over every pole of every loop; φ ≤ 0 is every damping and decay requirement met."""
    worst, grad = -math.inf, np.zeros(theta.size)
    for loop in loops:
        lam, left, right = linalg.eig(loop.matrix(theta), left=True, right=True)
        g_decay = lam.real + decay_rate
        g_damp = lam.real + min_damping * np.abs(lam)
        g = np.maximum(g_decay, g_damp)
        i = int(np.argmax(g))
        if g[i] <= worst:
            continue
        worst = float(g[i])
        w, v = left[:, i], right[:, i]
        dlam = np.einsum("i,kij,j->k", w.conj(), loop.D, v) / (w.conj() @ v)
        grad = dlam.real
        if g_damp[i] > g_decay[i] and abs(lam[i]) > 0:
            grad = grad + min_damping * np.real(np.conj(lam[i]) * dlam) / abs(lam[i])
    return worst, grad


def box_input_peaks(loops: Sequence[_Loop], theta: np.ndarray, corners: Sequence[dict]
                    ) -> np.ndarray:
    """max over the loops, the corners x0 and t ≥ 0 of each |u_i(t)| [SI] in the free
    response ẋ = A(θ) x from x(0) = x0: the peak the input limit bounds on the box of
    initial states, of which an LMI certificate (the invariant ellipsoid) is an upper
    bound. By the modal expansion u(t) = K V e^{Λt} V⁻¹ x0 (:func:`modal_peak`); inf
    where a loop is not stable or its eigenvectors are singular."""
    m = loops[0].G.shape[1]
    peak = np.zeros(m)
    for loop in loops:
        K = loop.gain(theta)
        lam, V = np.linalg.eig(loop.matrix(theta))
        # a marginal pole is bounded where it is not defective (cond V): the RMD rotor's
        # free angle at λ = 0 in still air (a guard) holds its value, it does not grow
        if lam.real.max() > MARGINAL * max(1.0, float(np.abs(lam).max())) or \
                np.linalg.cond(V) > 1e12:
            return np.full(m, math.inf)
        KV = K @ V
        names = loop.model.state_names
        for corner in corners:  # by state name: the models' lag states may differ
            c = np.linalg.solve(V, np.array([corner.get(n, 0.0) for n in names]))
            W = KV * c[None, :]
            for i in range(m):
                peak[i] = max(peak[i], modal_peak(lam, W[i]))
    return peak


MARGINAL = 1e-9
"""Poles with Re λ below this share of max(1, max |λ|) [1/s] count as marginal, not
unstable (:func:`box_input_peaks`): rounding leaves an exact zero pole at ±1e-16."""

PEAK_SAMPLES_PER_HALF_PERIOD = 8
"""Samples of :func:`modal_peak` per half period of the fastest significant mode: the
sampled maximum of a sinusoid lies within 1 − cos(π/16) = 1.9 % of its crest, which the
refinement of every sample within :data:`PEAK_REFINED` of the maximum then closes."""

PEAK_REFINED = 0.03
"""Samples within this share of the sampled maximum are refined (:func:`modal_peak`)."""


def modal_peak(lam: np.ndarray, a: np.ndarray, *, max_samples: int = 200_000) -> float:
    """sup over t ≥ 0 of |Re Σ_k a_k e^{λ_k t}| for stable poles λ (Re λ < 0), or
    marginal ones (Re λ = 0, e.g. a free coordinate's λ = 0, which holds its value).

    The time axis is sampled in chunks whose step resolves the fastest mode still
    significant there (:data:`PEAK_SAMPLES_PER_HALF_PERIOD`; a mode decayed below 1e-3 of
    the peak no longer sets the step, so stiff poles cost only their own short time), and
    the march stops where the envelope Σ_k |a_k| e^{Re λ_k t} falls below the peak found:
    nothing later can exceed it. So a slow mode (an aerodynamic lag's real pole) extends
    the horizon without the old fixed grid's loss of the oscillating modes' crests. The
    largest samples are then refined between their neighbours."""
    a = np.asarray(a, dtype=complex)
    keep = np.abs(a) > 0
    lam, a = np.asarray(lam)[keep], a[keep]
    if not a.size:
        return 0.0
    sigma, size = lam.real, np.abs(a)
    marginal = sigma >= -MARGINAL * max(1.0, float(np.abs(lam).max()))

    def u(t: np.ndarray) -> np.ndarray:
        return np.abs((a @ np.exp(lam[:, None] * t[None, :])).real)

    peak = float(u(np.zeros(1))[0])
    reference = max(peak, 1e-3 * float(size.sum()))
    candidates: list[tuple[float, float, float]] = [(peak, 0.0, 0.0)]  # (|u|, t, step)
    t0, used, chunk = 0.0, 0, 256
    while used < max_samples:
        level = size * np.exp(np.minimum(sigma, 0.0) * t0)
        if level.sum() <= peak:  # the envelope: no later time can exceed the peak
            break
        if marginal.any() and level[~marginal].sum() <= 1e-9 * max(peak, reference):
            # only marginal modes are left: the crests of those already sampled, unless
            # an undamped oscillation's crest was missed (sampled below, one period)
            rest = float(np.max(np.abs(lam[marginal])))
            if rest > 0:
                t = t0 + np.linspace(0.0, 2 * math.pi / rest, 4097)
                peak = max(peak, float(u(t).max()))
            else:
                peak = max(peak, float(u(np.array([t0]))[0]))
            break
        significant = level > 1e-3 * max(peak, reference)
        fastest = float(np.max(np.abs(lam[significant]))) if significant.any() else 0.0
        # a step resolving the fastest significant mode, and at least 1/50 of the
        # slowest significant decay's time constant (the envelope's horizon)
        decaying = significant & ~marginal
        slow = float(np.min(-sigma[decaying])) if decaying.any() else 1.0
        step = min(math.pi / (PEAK_SAMPLES_PER_HALF_PERIOD * max(fastest, 1e-12)),
                   0.02 / max(slow, 1e-12))
        t = t0 + step * np.arange(1, chunk + 1)
        values = u(t)
        top = float(values.max())
        if top >= (1 - PEAK_REFINED) * peak:
            for j in np.flatnonzero(values >= (1 - PEAK_REFINED) * max(peak, top)):
                candidates.append((float(values[j]), float(t[j]), step))
        peak = max(peak, top)
        t0, used = float(t[-1]), used + chunk
    best = peak
    candidates = [c for c in candidates if c[0] >= (1 - PEAK_REFINED) * peak]
    for _, tc, step in sorted(candidates, reverse=True)[:16]:
        if step > 0:
            fine = np.linspace(max(tc - step, 0.0), tc + step, 41)
            best = max(best, float(u(fine).max()))
    return best


def violation_value(loops: Sequence[_Loop], theta: np.ndarray, min_damping: float,
                    decay_rate: float) -> tuple[float, np.ndarray]:
    """φ(θ) of :func:`violation` without its gradient (zeros): eigenvalues alone."""
    worst = -math.inf
    for loop in loops:
        lam = np.linalg.eigvals(loop.matrix(theta))
        worst = max(worst, float(np.max(np.maximum(lam.real + decay_rate,
                                                   lam.real + min_damping * np.abs(lam)))))
    return worst, np.zeros(theta.size)


def bfgs(fun: Callable[[np.ndarray], tuple[float, np.ndarray]], x0: np.ndarray, *,
         max_iter: int = 200, stop: Callable[[float], bool] | None = None,
         xtol: float = 1e-9) -> tuple[np.ndarray, float, int]:
    """BFGS with a weak Wolfe line search on a nonsmooth function (Lewis & Overton,
    "Nonsmooth optimization via quasi-Newton methods", 2013): the method of HIFOO's
    search. Returns (x, f(x), evaluations); stops early when ``stop(f)`` holds."""
    x = np.asarray(x0, dtype=float).copy()
    f, g = fun(x)
    evaluations = 1
    H = np.eye(x.size)
    for _ in range(max_iter):
        if not math.isfinite(f) or (stop is not None and stop(f)):
            break
        d = -H @ g
        if not g @ d < 0:
            H = np.eye(x.size)
            d = -g
        if not np.linalg.norm(d) > 0:
            break
        # weak Wolfe: f(x + t d) <= f + c1 t g.d and g(x + t d).d >= c2 g.d
        lo, hi, t = 0.0, math.inf, 1.0
        found = None
        for _ in range(40):
            xt = x + t * d
            ft, gt = fun(xt)
            evaluations += 1
            if not (math.isfinite(ft) and ft <= f + 1e-4 * t * (g @ d)):
                hi = t
            elif gt @ d < 0.9 * (g @ d):
                lo = t
                found = (xt, ft, gt)  # sufficient decrease, curvature not yet
            else:
                found = (xt, ft, gt)
                lo = hi = t
                break
            t = 2 * lo if math.isinf(hi) else 0.5 * (lo + hi)
            if hi - lo < 1e-12 * max(1.0, lo):
                break
        if found is None:
            break
        xn, fn, gn = found
        s, y = xn - x, gn - g
        x, f, g = xn, fn, gn
        if np.linalg.norm(s) <= xtol * max(1.0, np.linalg.norm(x)):
            break
        sy = s @ y
        if sy > 1e-12 * np.linalg.norm(s) * np.linalg.norm(y):
            rho = 1.0 / sy
            V = np.eye(x.size) - rho * np.outer(s, y)
            H = V @ H @ V.T + rho * np.outer(s, s)
    return x, f, evaluations


def restarted_search(objective: Callable[[np.ndarray], float],
                     x0: Callable[[], np.ndarray] | np.ndarray, *,
                     max_evaluations: int, initial_step: float,
                     method: str = "nelder-mead", count: Callable[[], int]) -> None:
    """The derivative-free search of objectives that bisection makes piecewise constant
    (the nonlinear boundary stage, :mod:`ersa.design.nonlinear`): Nelder–Mead (or Powell)
    restarted with a halved simplex until ``count()`` evaluations are spent. ``x0`` is
    the start, or a callable giving the best point so far (read at each restart: the
    objective keeps its own record of the best)."""
    from scipy import optimize

    step = initial_step
    while count() < max_evaluations:
        budget = max_evaluations - count()
        start = np.asarray(x0() if callable(x0) else x0, dtype=float)
        n = start.size
        if method == "nelder-mead":
            simplex = np.vstack([start] + [start + step * np.eye(n)[k] for k in range(n)])
            optimize.minimize(objective, start, method="Nelder-Mead",
                              options={"maxfev": budget, "initial_simplex": simplex,
                                       "xatol": 2e-3, "fatol": 1e-4})
        else:
            optimize.minimize(objective, start, method="Powell",
                              options={"maxfev": budget, "xtol": 1e-3, "ftol": 1e-4})
        step *= 0.5


def integral_variance(A: np.ndarray, P: np.ndarray, index: int, duration: float) -> float:
    """Var ∫₀ᵀ x_i dt of the stationary response of ẋ = A x + noise with covariance P:
    2 [A⁻²(e^{AT} − I) − T A⁻¹] P at (i, i), from E[x(t+τ) x(t)ᵀ] = e^{Aτ} P. The drift
    of a free coordinate (the RMD rotor angle) over a scenario, whose rate x_i is stationary.

    Examples
    --------
    ẋ = −x + ξ (P = ½): Var = 2 · ½ (T − 1 + e^{−T}) = 9.00005 at T = 10.

    >>> round(integral_variance(np.array([[-1.0]]), np.array([[0.5]]), 0, 10.0), 5)
    9.00005
    """
    M = np.linalg.inv(A)
    X = M @ (M @ (linalg.expm(A * duration) - np.eye(A.shape[0]))) - duration * M
    return max(2.0 * float((X @ P)[index, index]), 0.0)


class _ScenarioFigures:
    """H2 figures of the verification scenario's linear model at θ: σ of the inputs, of
    the damper's kept coordinates (stroke), the RMS drift over the scenario of its free
    coordinates (the RMD rotor angle: the integral of its rate), and E|W_c| (J9 proxy)."""

    def __init__(self, config, damper, template, loop: _Loop, scale: np.ndarray,
                 tu: float, duration: float, spectrum: str, need_power: bool,
                 with_drift: bool) -> None:
        self.loop, self.scale, self.duration = loop, scale, duration
        model = loop.model
        self.shaping = _shaping(float(model.speed), tu, spectrum)
        names = model.state_names
        coords = tuple(damper.coordinates)
        self.stroke = [(c, names.index(c)) for c in coords if c in names]
        self.drift = [(c, names.index(f"{c}_dot")) for c in coords
                      if c not in names and f"{c}_dot" in names]
        self.power = None
        self.with_drift = with_drift
        if need_power:
            self._power_model(config, damper, template)

    def _power_model(self, config, damper, template) -> None:
        from ersa.design.parameters import symbolic_controller
        from ersa.models.system import build_model

        if config.structure is not None:
            raise ErsaError("min-energy needs a section model (the J9 proxy reads the "
                            "damper's power on the section's states)")
        params = gain_parameters(template)
        p = ca.SX.sym("p", params.start.size)
        controlled = dataclasses.replace(
            damper, controller=symbolic_controller(dataclasses.replace(
                damper, controller=template), config.section, params, p))
        full = build_model(config, controlled, parameters=p)
        self.full = full
        self.x0 = np.array(full.initial_state(**self.loop.model.operating_point), dtype=float)
        self.index = [full.index(n) for n in self.loop.model.state_names]
        self.row = full.output_names.index("power")
        n = self.loop.model.n_states + 2  # x, w, ẇ
        self.xi = np.random.default_rng(0).standard_normal((n, POWER_SAMPLES))
        self.power = full.outputs.map(POWER_SAMPLES)

    def __call__(self, theta: np.ndarray, final: bool = False) -> dict | None:
        """The figures, or None where the loop is unstable at the scenario's speed."""
        from ersa.design.h2 import augment, leaky, stationary_covariance

        model, loop = self.loop.model, self.loop
        A = loop.matrix(theta)
        try:
            P = stationary_covariance(A, model.B_w, self.shaping)
        except ErsaError:
            return None
        n = model.n_states
        K = loop.gain(theta)
        out = {"input_rms": np.sqrt(np.maximum(np.einsum("ij,jk,ik->i", K, P[:n, :n], K), 0)),
               "stroke_rms": {c: math.sqrt(max(P[i, i], 0)) for c, i in self.stroke},
               "drift_rms": {}}
        if self.drift and (self.with_drift or final):
            A_a = augment(leaky(A, self.shaping), model.B_w, self.shaping)[0]
            for c, i in self.drift:  # the free coordinate is the integral of its rate x_i
                out["drift_rms"][c] = math.sqrt(integral_variance(A_a, P, i, self.duration))
        if self.power is not None:
            # sample (x, w, ẇ) from their own covariance: the filter's states span
            # decades and w is a cancelling sum of them
            nf = self.shaping.A.shape[0]
            Ty = np.block([[np.eye(n), np.zeros((n, nf))],
                           [np.zeros((1, n)), self.shaping.C],
                           [np.zeros((1, n)), self.shaping.C @ self.shaping.A]])
            S = Ty @ P @ Ty.T
            d = np.sqrt(np.maximum(np.diag(S), 1e-300))
            L = d[:, None] * np.linalg.cholesky(S / np.outer(d, d) + 1e-12 * np.eye(d.size))
            z = L @ self.xi
            states = np.repeat(self.x0[:, None], POWER_SAMPLES, axis=1)
            states[self.index] += z[:n]
            states[-theta.size:] = (theta * self.scale)[:, None]
            w, wdot = z[n], z[n + 1]
            y = np.array(self.power(states, w, wdot, float(model.speed)))
            out["power"] = float(np.mean(np.abs(y[self.row])))
            out["J9_proxy"] = out["power"] * self.duration
        return out


def _template(damper, settings, models: Sequence[LinearModel]):
    """The controller structure (all its free numbers 1) and the current controller's
    parameters in it (None if the current controller has another structure)."""
    from ersa.controllers import GENERAL_CONTROLLERS, ScheduledStateFeedback, StateFeedback

    current = damper.controller
    measurements = tuple(models[0].measurement_names)
    m = len(models[0].input_names)
    general = isinstance(current, GENERAL_CONTROLLERS)
    if current is not None and settings.structure == "native" and not general:
        params = gain_parameters(current)
        return params.build(np.ones(params.start.size)), params.start
    ones = tuple(tuple(1.0 for _ in measurements) for _ in range(m))
    scheduled = settings.structure == "native" and damper.schedules()
    template = ScheduledStateFeedback(measurements, ones, ones) if scheduled \
        else StateFeedback(measurements, ones)
    start = None
    if current is not None and type(current) is type(template) and \
            tuple(current.measurements) == measurements:
        start = gain_parameters(current).start
        if start.size != gain_parameters(template).start.size:  # zero entries
            start = None
    return template, start


def _project(loops: Sequence[_Loop], controller) -> np.ndarray:
    """θ whose K(θ) is nearest (least squares, each column scaled by the target's) to a
    controller's gain at every model: how an LMI design becomes a start of any structure."""
    from ersa.design.lmi import model_gain

    rows, rhs = [], []
    for loop in loops:
        K = model_gain(controller, loop.model) @ loop.model.C_meas  # on the states
        w = 1.0 / np.maximum(np.abs(K).max(axis=0), 1e-300)
        rows.append((loop.G * w).reshape(loop.G.shape[0], -1).T)
        rhs.append((K * w).ravel())
    return np.linalg.lstsq(np.vstack(rows), np.concatenate(rhs), rcond=None)[0]


def _restore(good: np.ndarray, better: np.ndarray, check: Callable, steps: int = 30):
    """The point nearest ``better`` on the segment from ``good`` where ``check`` holds
    (bisection): an exact penalty's optimum may lie just outside the constraints.
    Returns (θ, check(θ)), or (``good``, None) where even ``good`` fails."""
    fig = check(better)
    if fig is not None:
        return better, fig
    best = (good, check(good))
    if best[1] is None:
        return best
    lo, hi = 0.0, 1.0
    for _ in range(steps):
        mid = 0.5 * (lo + hi)
        theta = good + mid * (better - good)
        f = check(theta)
        if f is not None:
            lo, best = mid, (theta, f)
        else:
            hi = mid
    return best


def design_tune(models: Sequence[LinearModel], settings, damper, section, req,
                config=None, progress: Callable[[str], None] | None = None) -> dict:
    """The ``tune`` method of :func:`ersa.design.design_controller` (``ersa design``).

    Multi-start nonsmooth tuning (see the comment above :data:`PENALTY`): no
    stabilising start is needed. The requirements: every pole of every design model, and
    of the models at still air and at a quarter of the highest design speed, with
    damping ζ ≥ ``req.min_damping`` and decay −Re λ ≥ ``req.decay_rate``, and a stable
    loop at the verification scenario's speed; there, at ``settings.tu``, the
    expected peak 3.5 σ of each input within its limit, of each kept damper coordinate
    within ``settings.max_stroke``, and of the drift of each free coordinate over
    ``settings.duration`` within ``settings.max_drift``. The objective
    (``settings.objective``): ``min-energy`` the J9 proxy T E|W_c| at the scenario,
    ``min-input`` the largest σ_u,i / u_max,i, ``max-speed`` the requirement margin φ
    (the most damping and decay: a higher critical speed).

    Raises
    ------
    NoGainFound
        No start reached the requirements: a different statement from infeasible.
    """
    from ersa.scenarios import Scenario

    say = progress or (lambda _text: None)
    objective = settings.objective or "min-input"
    template, current = _template(damper, settings, models)
    struct = structure(damper, section, template,
                       points=[dict(p) for p in {tuple(sorted(m.operating_point.items()))
                                                 for m in models}])
    n_p = struct.parameters.start.size
    # diagonal scaling: θ_k = 1 moves the loop by the open loop's largest |λ|
    radius = max(float(np.max(np.abs(np.linalg.eigvals(m.A)))) for m in models)
    size = np.zeros(n_p)
    for model in models:
        for k in range(n_p):
            G = np.array(struct.gain_for(model, np.eye(n_p)[k]))
            size[k] = max(size[k], float(np.linalg.norm(model.B_u @ G, 2)))
    scale = np.where(size > 0, radius / np.maximum(size, 1e-300), 1.0)
    scenario = Scenario(turbulence_intensity=settings.tu, duration=settings.duration)
    from ersa.design.model import design_models as _models

    if config is not None:
        # the scenario's model keeps the damper's free rates (the RMD rotor's, which its
        # power and its drift need) besides the design models' states
        first = models[0]
        extra = tuple(f"{c}_dot" for c in damper.coordinates
                      if f"{c}_dot" not in first.state_names)
        at = [m for m in _models(config, dataclasses.replace(damper, controller=None),
                                 speeds=[scenario.wind_speed],
                                 measurements=first.measurement_names + extra)
              if m.operating_point == first.operating_point][0]
    else:
        at = min((m for m in models if m.speed), key=lambda m: abs(m.speed - 35.0))
    loops = _loops(models, struct, scale)
    scen_loop = _loops([at], struct, scale)[0]
    scenario_figures = _ScenarioFigures(config, damper, template, scen_loop, scale,
                                        settings.tu, settings.duration, scenario.spectrum,
                                        objective == "min-energy" and config is not None,
                                        settings.max_drift is not None)
    corners = req.corners
    bounded = np.isfinite(np.asarray(req.max_input, dtype=float))

    def figures(theta, final: bool = False):
        """The scenario's figures and the peak of each input in the free response from the
        box of initial states at every design model (the bound the LMI certifies) and at
        the guards: from still air up (a loop within the limit at the design speeds
        exceeded it by 27 % in still air, light deck x MEMD)."""
        fig = scenario_figures(theta, final)
        if fig is not None and (hold_box or final):
            fig["box_input"] = box_input_peaks(loops + guard_loops, theta, corners) \
                if bounded.any() else np.zeros(bounded.size)
        return fig
    # guards: still air and a quarter of the highest design speed, where a loop tuned
    # near the target may be unstable. There the decay is required up to the open loop's
    # own (a mode no damper reaches, the undamped heave of a deck in still air, stays as
    # it is), never below 0; the scenario's loop must be stable for its figures.
    guards = []
    if config is not None:
        top = max((m.speed for m in models if m.speed), default=None)
        guards = _models(config, dataclasses.replace(damper, controller=None),
                         speeds=[None] + ([0.25 * top] if top else []),
                         measurements=models[0].measurement_names)
    guard_loops = _loops(guards, struct, scale)
    guard_decay = [min(req.decay_rate, max(-float(np.max(np.linalg.eigvals(g.A).real)), 0.0))
                   + 0.0 for g in guards]  # + 0.0: no −0
    slack = 1e-9 * radius  # a marginal mode of the open loop stays marginal
    # the decay of each design model: the requirement's, or (relax_decay, where no start
    # met the default one) capped by the open loop's slowest stable pole there
    model_decay = [float(req.decay_rate)] * len(models)
    unit = 0.01 * float(np.median([np.median(np.abs(np.linalg.eigvals(m.A))) for m in models]))
    # the search stops below −margin: half a unit, or (decay relaxed) half the least
    # relaxed decay, which a pole the damper barely reaches cannot pass by any gain
    margin = [0.5 * unit]
    u_max = np.asarray(req.max_input, dtype=float)
    max_stroke, max_drift = settings.max_stroke, settings.max_drift
    box = ", ".join(f"|{k}| <= {abs(v):g}" for k, v in req.corners[0].items())
    # the free response from the box within an asked --max-input is a bound; within the
    # damper's own limit it is reported with the largest box where it holds (the peak is
    # linear in the box), as the lmi method certifies a smaller box there
    hold_box = getattr(settings, "max_input", None) is not None or \
        bool(getattr(settings, "box_bound", False))

    def parts(theta, gradients: bool = True):
        """φ of the design models and of the guards (≤ 0: met), with gradients (zero
        without ``gradients``: the poles alone, by numpy, for the penalty's values)."""
        if len(set(model_decay)) == 1:
            v, g = (violation if gradients else violation_value)(
                loops, theta, req.min_damping, model_decay[0])
        else:
            v, g = -math.inf, np.zeros(n_p)
            for loop, decay in zip(loops, model_decay, strict=True):
                a, b = (violation if gradients else violation_value)(
                    [loop], theta, req.min_damping, decay)
                if a > v:
                    v, g = a, b
        vg, gg = -math.inf, np.zeros(n_p)
        for loop, decay in zip(guard_loops, guard_decay, strict=True):
            a, b = (violation if gradients else violation_value)([loop], theta, 0.0, decay)
            if a > vg:
                vg, gg = a, b
        return v, g, vg - slack, gg

    def phi(theta):
        """The search's φ: below −margin when the design models are below it and the
        guards below 0; inf beyond :data:`THETA_BOUND` (no physical gain lies there, and
        the H2 and peak figures of such loops are rounding)."""
        if np.max(np.abs(theta)) > THETA_BOUND:
            return math.inf, np.zeros(n_p)
        v, g, vg, gg = parts(theta)
        return (vg - margin[0], gg) if vg - margin[0] > v else (v, g)

    def meets(theta) -> bool:
        v, _, vg, _ = parts(theta)
        return v <= 0 and vg <= 0

    def bounds(fig) -> list[tuple[str, float, float]]:
        """(name, value, limit) of each bound of the scenario."""
        rows = [(f"peak {n} [{u}]", PEAK_FACTOR * s, lim) for n, u, s, lim in zip(
            damper.inputs, req.input_units, fig["input_rms"], u_max, strict=False)
            if math.isfinite(lim)]
        if hold_box:
            rows += [(f"peak {n} [{u}] from the box {box}", p, lim) for n, u, p, lim in zip(
                damper.inputs, req.input_units, fig["box_input"], u_max, strict=False)
                if math.isfinite(lim)]
        if max_stroke is not None:
            rows += [(f"peak {c}", PEAK_FACTOR * s, max_stroke)
                     for c, s in fig["stroke_rms"].items()]
        if max_drift is not None:
            rows += [(f"drift of {c} in {settings.duration:g} s", PEAK_FACTOR * s, max_drift)
                     for c, s in fig["drift_rms"].items()]
        return rows

    starts: list[tuple[str, np.ndarray]] = [("zero gain", np.zeros(n_p))]
    if current is not None:
        starts.append(("current controller", current / scale))
    if settings.lmi_start:  # the LMI design, where feasible, is one start among others
        from ersa.design.lmi import lmi_design

        try:
            lmi = lmi_design(models, req, scheduled=settings.structure == "native"
                             and damper.schedules()).controller
            starts.append(("LMI design", _project(loops, lmi)))
        except ErsaError as exc:  # SynthesisInfeasible among them
            say(f"tune: no LMI start ({str(exc).splitlines()[0][:100]})")
    rng = np.random.default_rng(settings.seed)
    radii = (0.01, 0.03, 0.1, 0.3, 1.0)
    for j in range(settings.starts):
        starts.append((f"random {j + 1}", radii[j % len(radii)] * rng.standard_normal(n_p)))
    say(f"tune: {len(starts)} starts, {n_p} parameters, objective {objective}")
    reference = None
    if current is not None:
        reference = figures(current / scale)

    def objective_value(theta, fig=None) -> float:
        if objective == "max-speed":
            return parts(theta)[0] / unit
        fig = figures(theta) if fig is None else fig
        if fig is None:
            return math.inf
        if objective == "min-energy":
            return fig["J9_proxy"] / j9_unit
        limits = np.where(np.isfinite(u_max), u_max, u_unit)
        return float(np.max(PEAK_FACTOR * fig["input_rms"] / limits))

    def penalised(theta) -> tuple[float, np.ndarray]:
        def value(th):
            if np.max(np.abs(th)) > THETA_BOUND:
                return math.inf
            v, _, vg, _ = parts(th, gradients=False)
            pen = max(0.0, v / unit) + max(0.0, vg / unit)
            fig = figures(th)
            if fig is None:
                return math.inf
            pen += sum(max(0.0, val / lim - 1) for _, val, lim in bounds(fig))
            return objective_value(th, fig) + PENALTY * pen
        f0 = value(theta)
        if not math.isfinite(f0):
            return f0, np.zeros(n_p)
        grad = np.zeros(n_p)
        for k in range(n_p):  # forward differences: the H2 terms are smooth
            h = 1e-6 * max(1.0, abs(theta[k]))
            e = np.zeros(n_p)
            e[k] = h
            fk = value(theta + e)
            grad[k] = (fk - f0) / h if math.isfinite(fk) else 0.0
        return f0, grad

    def ok(theta):
        """The figures where every requirement holds at θ (None otherwise)."""
        if not meets(theta):
            return None
        fig = figures(theta)
        if fig is None or any(val > lim * (1 + 1e-6) for _, val, lim in bounds(fig)):
            return None
        return fig

    def search():
        """Every start by BFGS on φ: those that meet the requirements, and the best."""
        found, best = [], (math.inf, None, "")
        for label, theta0 in starts:
            theta, value, _ = bfgs(lambda th: phi(th), theta0, max_iter=150,
                                   stop=lambda f: f < -margin[0])
            if value < best[0]:
                best = (value, theta, label)
            if meets(theta) and figures(theta) is not None:
                found.append((label, theta))
        return found, best

    results = []
    feasible, best_phi = search()
    relaxed_note = ""
    if not feasible and getattr(settings, "relax_decay", False):
        relaxed = [relaxed_decay(m.A, req.decay_rate) for m in models]
        if relaxed != model_decay:
            relaxed_note = (f"the default decay rate {req.decay_rate:g} 1/s, met by no start, "
                            f"relaxed to {RELAXED_DECAY_SHARE:g} x the open loop's slowest "
                            "stable pole: " + ", ".join(
                                f"{d:.3g} 1/s at {m.label}" for m, d in
                                zip(models, relaxed, strict=True) if d < req.decay_rate))
            say(f"tune: {relaxed_note}")
            model_decay[:] = relaxed
            margin[0] = min(0.5 * unit, 0.5 * min(relaxed))
            feasible, best_phi = search()
    if not feasible:
        worst = best_phi[0]
        raise NoGainFound(
            f"tune: no gain found after {len(starts)} starts ("
            + ", ".join(label for label, _ in starts if not label.startswith("random"))
            + f", {settings.starts} random) that meets damping {req.min_damping:g} and decay "
            f"{_decay_words(model_decay)} 1/s at every design model: the best, from the "
            f"{best_phi[2]}, leaves max(Re l + decay, Re l + zeta |l|) = {worst:+.4g} 1/s. "
            "This is not a proof that no gain exists; try more --starts, another "
            "--structure or lower requirements")
    say(f"tune: {len(feasible)} of {len(starts)} starts meet the damping and decay "
        "requirements")
    first_fig = figures(feasible[0][1])
    j9_unit = ((reference or {}).get("J9_proxy") or (first_fig or {}).get("J9_proxy") or 1.0)
    u_unit = np.where(np.isfinite(u_max), u_max, PEAK_FACTOR * np.maximum(
        (reference or first_fig)["input_rms"], 1e-300))
    distinct: list[tuple[float, str, np.ndarray]] = []
    for label, theta in feasible:  # starts that ended at one point count once
        if not any(np.allclose(theta, t, rtol=1e-3, atol=1e-6) for _, _, t in distinct):
            distinct.append((objective_value(theta), label, theta))
    distinct.sort(key=lambda r: r[0])
    for _, label, theta0 in distinct[:REFINED]:
        theta, value, _ = bfgs(penalised, theta0, max_iter=40)
        theta, fig = _restore(theta0, theta, ok)
        if fig is None:  # the start meets the damping, not a bound of the scenario
            theta, fig = theta0, figures(theta0)
        met = all(val <= lim * (1 + 1e-6) for _, val, lim in bounds(fig))
        results.append((not met, objective_value(theta, fig), label, theta, fig))
        say(f"tune: from the {label}: objective {results[-1][1]:.5g}"
            + ("" if met else " (a bound of the scenario not met)"))
    results.sort(key=lambda r: (r[0], r[1]))
    unmet, obj, label, theta, fig = results[0]
    fig = figures(theta, final=True)
    if unmet:
        rows = "; ".join(f"{n} {v:.4g} > {lim:.4g}" for n, v, lim in bounds(fig)
                         if v > lim * (1 + 1e-6))
        raise NoGainFound(f"tune: no gain found after {len(starts)} starts that meets the "
                          f"scenario's bounds as well ({rows}); this is not a proof that "
                          "none exists: relax the bound or try more --starts", "bounds")
    p = theta * scale
    controller = struct.parameters.build([float(v) for v in p])
    constraints = []
    for loop, decay in zip(guard_loops, guard_decay, strict=True):
        lam = np.linalg.eigvals(loop.matrix(theta))
        value = float(-np.max(lam.real))
        constraints.append({"name": "decay_rate (guard)", "model": loop.model.label,
                            "value": value, "bound": decay, "kind": "lower",
                            "active": bool(abs(value - decay) < 1e-3),
                            "met": bool(value >= decay - 1e-9 - slack)})
    for loop, decay_m in zip(loops, model_decay, strict=True):  # numpy's poles, not phi's
        lam = np.linalg.eigvals(loop.matrix(theta))
        zeta = float(np.min(damping_ratios(lam)))
        decay = float(-np.max(lam.real))
        label_m = loop.model.label
        constraints.append({"name": "min_damping", "model": label_m, "value": zeta,
                            "bound": req.min_damping, "kind": "lower", "active":
                            bool(abs(zeta - req.min_damping) < 1e-3),
                            "met": bool(zeta >= req.min_damping - 1e-9)})
        constraints.append({"name": "decay_rate" + (" (relaxed)" if decay_m < req.decay_rate
                                                    else ""),
                            "model": label_m, "value": decay,
                            "bound": decay_m, "kind": "lower", "active":
                            bool(abs(decay - decay_m) < 1e-3),
                            "met": bool(decay >= decay_m - 1e-9)})
    for name, value, limit in bounds(fig):
        where = "every design model and guard (free response)" if "from the box" in name \
            else scen_loop.model.label + " (scenario, H2)"
        constraints.append({"name": name, "model": where,
                            "value": value, "bound": limit, "kind": "upper",
                            "active": bool(value > 0.999 * limit),
                            "met": bool(value <= limit * (1 + 1e-6))})
    names = {"max-speed": "requirement margin max(Re l + decay, Re l + zeta |l|) [1/s]",
             "min-energy": f"J9 proxy T E|W_c| at {at.speed:g} m/s [J/m]",
             "min-input": "largest peak |u_i| / u_max,i (3.5 sigma, H2) at the scenario"}
    value = {"max-speed": parts(theta)[0], "min-energy": (fig or {}).get("J9_proxy"),
             "min-input": objective_value(theta) if objective == "min-input" else None}
    summary = {"name": names[objective], "value": value[objective], "start": label,
               "starts": len(starts), "starts_meeting_requirements": len(feasible),
               "scenario": {"speed": at.speed, "input_rms": fig["input_rms"].tolist(),
                            "stroke_rms": fig["stroke_rms"], "drift_rms": fig["drift_rms"],
                            "J9_proxy": fig.get("J9_proxy")},
               "current_J9_proxy": (reference or {}).get("J9_proxy"),
               "box_input_peak": fig["box_input"].tolist(),
               "box_within_limit": _box_within(req, fig["box_input"])}
    say(f"tune: best from the {label}; {names[objective]} {summary['value']}")
    if relaxed_note:
        summary["relaxed_decay"] = relaxed_note
    return {"controller": controller, "status": "tuned (not certified)"
            + (f"; {relaxed_note}" if relaxed_note else ""),
            "objective": summary, "constraints": tuple(constraints)}


def _decay_words(decays: Sequence[float]) -> str:
    """The decay requirement of the design models in words: one value, or each."""
    if len(set(decays)) == 1:
        return f"{decays[0]:g}"
    return "(" + ", ".join(f"{d:.3g}" for d in decays) + ")"


def _box_within(req, peaks: np.ndarray) -> dict[str, float]:
    """The largest box of initial states, by state name, whose free response keeps every
    bounded input within its limit: the peaks scale with the box."""
    limits = np.asarray(req.max_input, dtype=float)
    finite = np.isfinite(limits) & (np.asarray(peaks) > 0)
    factor = min(1.0, float(np.min(limits[finite] / np.asarray(peaks)[finite]))) \
        if finite.any() else 1.0
    return {k: abs(v) * factor for k, v in req.corners[0].items()}


PEAK_FACTOR = 3.5
"""Expected peak / RMS of a Gaussian input over some hundred cycles (Davenport's factor)."""
