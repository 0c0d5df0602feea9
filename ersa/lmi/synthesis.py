"""LMI synthesis of the vertex gains K1 (ρ = +1) and K2 (ρ = −1), posed in cvxpy and solved
by Clarabel.

At each vertex the state feedback u = K z is found from Q = P⁻¹ ≻ 0 and Y = K Q with

* decay rate σ:         A Q + Q Aᵀ + B Y + Yᵀ Bᵀ + 2σ Q ⪯ 0   (V = zᵀ P z decays as e^(−2σs));
* initial states:       Q ⪰ r² I                                (the ball ‖z0‖ ≤ r lies in
                                                                  the invariant ellipsoid);
* torque bound:         [[u_max², Y], [Yᵀ, Q]] ⪰ 0              (|u| ≤ u_max on the ellipsoid);
* gain size:            minimise ‖Y‖_F (with Q ⪰ r² I, ‖K‖ ≤ ‖Y‖ / r²).

What this guarantees, and what it does not: each vertex certificate proves the decay rate
of the *linear* model frozen at its vertex, within the torque bound. Between the vertices
the law blends K1 and K2 (Eq. 12), and at ρ = 0 (arms vertical) the motors reach the deck
only through their reaction torque −u/β_c (1/β_c ≈ 0.026 for the example, against about
0.23 at the vertices), so with no structural damping no single quadratic Lyapunov function
proves a useful decay over all of [−1, 1]. The blended law over ρ, the critical speed with
aerodynamics and the nonlinear boundary are therefore *verified* afterwards
(:func:`ersa.design.era.verify_gains`), not certified.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import cvxpy as cp
import numpy as np

from ersa.config import Config
from ersa.controllers import GainScheduled
from ersa.errors import InputError, LMIInfeasible
from ersa.lmi.model import DesignModel, design_model
from ersa.lmi.multimodel import solve_sdp
from ersa.models.damper import Damper
from ersa.numerics import find_root, solve_convex, solved, status_text

MAX_DESIGN_SPEED = 1000.0
"""Largest design wind speed [m/s]: far above any wind, below overflow of the model."""
MAX_NORMALISED = 1e6
"""Largest value of an :class:`LMISettings` field: they are normalised, of order one."""


@dataclass(frozen=True)
class LMISettings:
    """Requirements of the synthesis (normalised units of docs/theory.md §7).

    Parameters
    ----------
    decay_rate : float
        σ, in 1/(normalised time s = t/τ); the physical rate is σ/τ [1/s].
    u_max : float
        Bound of the normalised torque u = M J/(k_α J_c) for initial states in the ball.
    radius : float
        r, the radius of that ball in z.
    gain_weight : float
        Weight of the gain-size penalty; 0 (the default) poses a feasibility problem,
        whose central solution Clarabel returns.
    """

    decay_rate: float = 0.2
    u_max: float = 6.0
    radius: float = 1.0
    gain_weight: float = 0.0

    def __post_init__(self) -> None:
        for name in ("u_max", "radius"):
            if not (getattr(self, name) > 0 and math.isfinite(getattr(self, name))):
                raise InputError(f"{name} must be positive, got {getattr(self, name)}", name)
        for name in ("decay_rate", "gain_weight"):
            if not (getattr(self, name) >= 0 and math.isfinite(getattr(self, name))):
                raise InputError(f"{name} must not be negative, got {getattr(self, name)}",
                                 name)
        for name in ("decay_rate", "u_max", "radius", "gain_weight"):
            if getattr(self, name) > MAX_NORMALISED:  # squares would overflow the LMI data
                raise InputError(f"{name} = {getattr(self, name):g} exceeds "
                                 f"{MAX_NORMALISED:g} (normalised units, of order 1)", name)


@dataclass(frozen=True, eq=False)
class VertexCertificate:
    """Gain and certificate of one vertex."""

    rho: float
    K: np.ndarray              # (n,) gain on the design state
    Q: np.ndarray              # P⁻¹
    P: np.ndarray              # Lyapunov matrix of V = zᵀ P z
    decay_rate: float          # −max Re λ(A + B K), normalised
    status: str
    solve_seconds: float


@dataclass(frozen=True, eq=False)
class LMIDesign:
    """The synthesised gains, their certificates and the solver's account."""

    K1: tuple[float, float, float, float]
    K2: tuple[float, float, float, float]
    vertices: tuple[VertexCertificate, VertexCertificate]
    settings: LMISettings
    solve_seconds: float
    design_speed: float | None = None
    details: dict = field(default_factory=dict)

    @property
    def status(self) -> str:
        return "optimal" if all(v.status == "optimal" for v in self.vertices) else \
            ",".join(v.status for v in self.vertices)

    @property
    def decay_rate(self) -> float:
        """The smaller achieved vertex decay rate (normalised)."""
        return min(v.decay_rate for v in self.vertices)

    @property
    def controller(self) -> GainScheduled:
        return GainScheduled(self.K1, self.K2)

    def summary(self) -> dict:
        return {"K1": list(self.K1), "K2": list(self.K2), "status": self.status,
                "decay_rate": self.decay_rate, "solve_seconds": self.solve_seconds,
                "vertex_decay_rates": [v.decay_rate for v in self.vertices],
                "requested": {"decay_rate": self.settings.decay_rate,
                              "u_max": self.settings.u_max, "radius": self.settings.radius},
                "design_speed": self.design_speed}


def _problem(model: DesignModel, settings: LMISettings, constraints: tuple[str, ...],
             decay_rate: float | cp.Parameter | None = None):
    """The vertex LMIs of ``constraints``; ``decay_rate`` (default: the settings') may be a
    ``cp.Parameter``, so that a search over it builds the problem once."""
    n = model.n_states
    sigma = settings.decay_rate if decay_rate is None else decay_rate
    A, B = model.A, model.B
    z = 4  # the law of Eq. (12) feeds back z only: Y and Q are kept block diagonal
    if n > z:
        Qz = cp.Variable((z, z), symmetric=True)
        Qw = cp.Variable((n - z, n - z), symmetric=True)
        Q = cp.bmat([[Qz, np.zeros((z, n - z))], [np.zeros((n - z, z)), Qw]])
        Yz = cp.Variable((1, z))
        Y = cp.hstack([Yz, np.zeros((1, n - z))])
    else:
        Q = cp.Variable((n, n), symmetric=True)
        Y = cp.Variable((1, n))
        Qz, Yz = Q, Y
    eps = 1e-7
    cons = [Q >> eps * np.eye(n)]
    if "decay" in constraints:
        lyap = A @ Q + Q @ A.T + B @ Y + Y.T @ B.T + 2 * sigma * Q
        cons.append(0.5 * (lyap + lyap.T) << -eps * np.eye(n))
    # u = K z depends on z alone, so the ball and the torque bound concern the z block
    if "ball" in constraints:
        cons.append(Qz >> settings.radius**2 * np.eye(z))
    if "torque" in constraints:
        block = cp.bmat([[np.array([[settings.u_max**2]]), Yz], [Yz.T, Qz]])
        cons.append(0.5 * (block + block.T) >> 0)
    objective = cp.Minimize(settings.gain_weight * cp.norm(Yz, "fro")) \
        if settings.gain_weight else cp.Minimize(0)
    return cp.Problem(objective, cons), Q, Y


# The decay and torque LMIs are homogeneous in (Q, Y): shrinking Q always meets the torque
# bound, so only the decay alone, or all three with the ball, can be infeasible.
_SETS = (("decay",), ("decay", "torque", "ball"))
_ADVICE = {
    ("decay",): "the decay-rate requirement alone cannot be met: lower decay_rate",
    ("decay", "torque", "ball"): "the torque bound cannot hold on the whole ball of initial "
                                 "states at this decay rate: shrink radius, raise u_max or "
                                 "lower decay_rate",
}
_REMEDY = {("decay",): ("decay_rate",), ("decay", "torque", "ball"): ("radius", "u_max",
                                                                     "decay_rate")}


def largest_decay_rate(model: DesignModel, upper: float, tol: float = 1e-3) -> float:
    """The largest decay rate whose LMI alone is feasible, by bisection below ``upper``.

    With the aeroelastic augmentation the weakly damped heave mode, which u does not reach
    directly, caps it. The LMI is built once, with the decay rate a ``cp.Parameter``.

    Parameters
    ----------
    model : DesignModel
    upper : float
        Upper end of the search (normalised decay rate).
    tol : float
        Width of the final bracket; its feasible end is returned.
    """
    sigma = cp.Parameter(nonneg=True)
    problem, _, _ = _problem(model, LMISettings(), ("decay",), sigma)

    def infeasible(rate: float) -> float:  # ±1: the search narrows onto the switch
        sigma.value = rate
        # retried as every SDP of ersa.lmi is: near the edge Clarabel may stop with an error
        # on a feasible problem, which is no proof of infeasibility
        return -1.0 if solved(solve_sdp(problem)) else 1.0

    found = find_root(infeasible, 0.0, upper, f_lo=-1.0, xtol=tol)
    return found.hi if found.uncertain else found.lo


def synthesize_vertex(model: DesignModel, settings: LMISettings) -> VertexCertificate:
    """Gain and certificate at one vertex; raises :class:`LMIInfeasible` with a diagnosis."""
    start = time.perf_counter()
    problem, Q, Y = _problem(model, settings, _SETS[-1])
    status = solve_convex(problem)
    if not solved(status):
        for subset in _SETS:  # the smallest constraint set that already fails
            sub, _, _ = _problem(model, settings, subset)
            sub_status = solve_convex(sub)
            if not solved(sub_status):
                advice = _ADVICE[subset]
                if subset == ("decay",):
                    best = largest_decay_rate(model, settings.decay_rate)
                    advice += f" (at most about {best:.3g} is feasible here)"
                raise LMIInfeasible(model.rho, " + ".join(subset) + " constraints", advice,
                                    status_text(sub_status), _REMEDY[subset])
        raise LMIInfeasible(model.rho, "all constraints together", _ADVICE[_SETS[-1]],
                            status_text(status), _REMEDY[_SETS[-1]])
    Qv = np.asarray(Q.value, dtype=float)
    Qv = 0.5 * (Qv + Qv.T)
    K = (np.asarray(Y.value, dtype=float) @ np.linalg.inv(Qv)).ravel()
    closed = model.A + model.B @ K[None, :]
    decay = float(-np.max(np.linalg.eigvals(closed).real))
    return VertexCertificate(model.rho, K, Qv, np.linalg.inv(Qv), decay, status,
                             time.perf_counter() - start)


def design_gains(config: Config, damper: str | Damper | None = None,
                 settings: LMISettings | None = None,
                 design_speed: float | None = None) -> LMIDesign:
    """K1 and K2 of Eq. (12) by vertex LMIs at ρ = +1 and ρ = −1.

    Parameters
    ----------
    config : Config
    damper : str, Damper or None
        The ERA damper: a name of ``config``, a description, or None for the file's only
        ERA.
    settings : LMISettings, optional
        Decay rate, torque bound and ball radius (the defaults of :class:`LMISettings`).
    design_speed : float, optional
        Mean wind speed [m/s] of an aeroelastically augmented design model.

    Returns
    -------
    LMIDesign

    Raises
    ------
    LMIInfeasible
        With the constraint set that fails and a remedy.

    Examples
    --------
    >>> import ersa
    >>> from ersa.lmi import LMISettings, design_gains
    >>> design = design_gains(ersa.load_config(ersa.example_path()), "era")
    >>> design.status, design.decay_rate >= 0.2 - 1e-6
    ('optimal', True)
    """
    settings = settings or LMISettings()
    if design_speed is not None and not (0 < design_speed <= MAX_DESIGN_SPEED):
        raise InputError(f"the design wind speed must be positive and at most "
                         f"{MAX_DESIGN_SPEED:g} m/s, got {design_speed:g}", "design_speed")
    start = time.perf_counter()
    vertices = tuple(synthesize_vertex(design_model(config, damper, rho, design_speed),
                                       settings) for rho in (1.0, -1.0))
    K1, K2 = (tuple(float(k) for k in v.K[:4]) for v in vertices)
    return LMIDesign(K1, K2, vertices, settings, time.perf_counter() - start, design_speed)


def common_lyapunov(matrices, decay_rate: float = 0.0, margin: np.ndarray | None = None
                    ) -> np.ndarray | None:
    """The P ≻ 0 of least trace with Aᵢᵀ P + P Aᵢ + 2σ P ⪯ −M for every Aᵢ, or None.

    One P for all the matrices proves a common quadratic Lyapunov function, e.g. for the
    blended law frozen over a range of ρ. For a single stable A, σ = 0 and M ≻ 0 it is the
    solution of the Lyapunov equation Aᵀ P + P A = −M.

    Parameters
    ----------
    matrices : sequence of (n, n) arrays
        The Aᵢ.
    decay_rate : float
        σ ≥ 0.
    margin : (n, n) array, optional
        M ≻ 0 (default 10⁻⁶ I).

    Returns
    -------
    numpy.ndarray or None
        P, or None when the LMIs are infeasible.
    """
    matrices = [np.asarray(a, dtype=float) for a in matrices]
    return CommonLyapunov(matrices[0].shape[0], len(matrices), decay_rate, margin)(matrices)


class CommonLyapunov:
    """:func:`common_lyapunov` for ``count`` matrices of size n, built once.

    The matrices are ``cp.Parameter`` objects, so a search that asks the question for many sets
    of matrices (e.g. over a range of ρ) compiles the LMIs a single time.
    """

    def __init__(self, n: int, count: int, decay_rate: float = 0.0,
                 margin: np.ndarray | None = None) -> None:
        margin = 1e-6 * np.eye(n) if margin is None else np.asarray(margin, dtype=float)
        self.matrices = [cp.Parameter((n, n)) for _ in range(count)]
        self.P = cp.Variable((n, n), symmetric=True)
        cons = [self.P >> 1e-9 * np.eye(n)]
        for a in self.matrices:
            lhs = a.T @ self.P + self.P @ a + 2 * decay_rate * self.P + margin
            cons.append(0.5 * (lhs + lhs.T) << 0)
        self.problem = cp.Problem(cp.Minimize(cp.trace(self.P)), cons)

    def __call__(self, matrices) -> np.ndarray | None:
        """The P of least trace for these matrices, or None."""
        if len(matrices) != len(self.matrices):
            raise ValueError(f"expected {len(self.matrices)} matrices, got {len(matrices)}")
        for parameter, a in zip(self.matrices, matrices, strict=True):
            parameter.value = np.asarray(a, dtype=float)
        if not solved(solve_convex(self.problem)):
            return None
        value = np.asarray(self.P.value, dtype=float)
        return 0.5 * (value + value.T)
