"""Structured controller tuning by nonlinear programming: CasADi ``nlpsol`` with IPOPT.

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
from collections.abc import Sequence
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
                 "ipopt.tol": 1e-8, "ipopt.acceptable_tol": 1e-6}
"""IPOPT quiet (nothing on stdout)."""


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
        Aa0 = np.block([[A_start, coupling], [np.zeros((nf, n)), shaping.A]])
        Ba = np.vstack([np.zeros((n, 1)), shaping.B])
        P0 = linalg.solve_continuous_lyapunov(Aa0, -Ba @ Ba.T)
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
    for _ in range(RESTARTS):
        # a real pair that met and left the axis cannot be followed by its variables, so
        # a requirement may fail at numpy's poles: start again from the solution, with
        # numpy's poles there, and keep the better
        if result.success or not np.all(np.isfinite(result.parameters)) or \
                max(np.max(lam.real) for lam in result.poles) >= 0:
            break
        again = _solve(models, settings, start, result.parameters, scale)
        if not again.success and min(again.min_damping) <= min(result.min_damping):
            break
        result = again
    return dataclasses.replace(result, solve_seconds=time.perf_counter() - started)


def _solve(models: Sequence[LinearModel], settings: TuneSettings, start: Structure,
           p0: np.ndarray, scale: np.ndarray) -> TuneResult:
    """One NLP from parameters p0 (θ = p / scale)."""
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
        u0 = np.maximum(np.diag(K0 @ P0 @ K0.T), 1e-300)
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




def design_tune(models: Sequence[LinearModel], settings, damper, section, req) -> dict:
    """The ``tune`` method of :func:`ersa.design.design_controller` (``ersa design``).

    The start is the damper's current controller when it has the requested structure
    (``native``: its own type; ``state-feedback``: a general controller on the models'
    measurements), else the LMI design of the same models and requirements. The
    objective is the least input RMS under turbulence (Tu = ``settings.tu``) for the
    damping and decay requirements at every model; a stated input bound u_max is required
    of the expected peak, σ_u ≤ u_max / 3.5 (a Gaussian peak factor for some hundred
    response cycles), at every model.

    Returns
    -------
    dict
        ``controller``, ``status``, ``objective`` ({name, value}), ``constraints`` (dicts
        with value, bound, active) and ``result`` (the :class:`TuneResult`).
    """
    from ersa.controllers import GENERAL_CONTROLLERS

    current = damper.controller
    general = isinstance(current, GENERAL_CONTROLLERS)
    usable = current is not None and (
        (settings.structure == "native" and not general) or
        (settings.structure == "state-feedback" and general and
         tuple(current.measurements) == tuple(models[0].measurement_names)))
    if not usable:
        from ersa.design.lmi import lmi_design

        current = lmi_design(models, req, scheduled=settings.structure == "native"
                             and damper.schedules()).controller
    limits = [u / PEAK_FACTOR if math.isfinite(u) else None for u in req.max_input]
    tune_settings = TuneSettings(
        min_damping=req.min_damping, min_decay=max(req.decay_rate, 1e-6),
        turbulence_intensity=settings.tu,
        max_input_rms=None if all(v is None for v in limits) else
        tuple(v if v is not None else math.inf for v in limits))
    result = tune_controller(models, tune_settings, structure(damper, section, current))
    if not result.success:
        raise ErsaError(f"tune: {result.status}; the requirements do not hold at the "
                        f"design (least damping ratio {min(result.min_damping):.4g}, "
                        f"required {req.min_damping:g}); relax --min-damping or --max-input")
    return {"controller": result.controller, "status": result.status,
            "objective": {"name": "mean (sigma_u / sigma_u,start)^2 at the design models",
                          "value": result.objective},
            "constraints": tuple(c.summary() for c in result.constraints),
            "result": result}


PEAK_FACTOR = 3.5
"""Expected peak / RMS of a Gaussian input over some hundred cycles (Davenport's factor)."""
