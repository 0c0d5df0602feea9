"""Optimal-control bound of the free-vibration boundary: the best any controller can do.

For a damper with inputs, :func:`optimal_bound` finds at each initial rotation α0 the
highest wind speed at which *some* input history within the actuator's limits still makes
the deck's free vibration decay, on the model ersa builds (the deck, the damper, the RFA
lag states). Per trial speed v an optimal control problem is solved by direct multiple
shooting in CasADi (IPOPT, exact Hessian), with a shooting node at every step of an
explicit Runge–Kutta scheme (DOP853's eighth-order step by default, ``BoundSettings.method``)
and the NLP's functions compiled to C once per model and grid (:func:`bound_solver`):

    minimise   E_deck(T) + W · J9        over u(t) piecewise constant on intervals Δ
    subject to x(0) = x0(α0), x_{k+1} = F(x_k, u_k, v) (Runge–Kutta steps), |u| ≤ u_max,
               |u_{k+1} − u_k| ≤ r_max Δ,

with E_deck = ½mḣ² + ½Iα̇² + ½k_h h² + ½k_α α² [J/m] (the deck's own energy) and J9 the
control energy ∫|W_c| dt of Eq. (29) (smoothed for the optimiser, exact in the reports).
The optimal torques are then replayed open loop through the compiled simulator
(:func:`ersa.sim.openloop.simulate_inputs`, not the optimiser's integrator) and judged by
the boundary's end-to-start rule (:class:`ersa.analysis.ClassifierSettings`
``decay_ratio``: the response decays when its amplitude at the end is below 0.9 of the
start's), with the deck's energy amplitude √E_deck as the amplitude. The envelope fit of
:func:`ersa.analysis.classify_response` is not used on α here: the optimal torques switch
between their bounds and add fast wiggles whose extrema it counts as half cycles. The speed is
bracketed and bisected (:func:`ersa.analysis.find_threshold`) from the current
controller's boundary upwards (:func:`_bracket_and_bisect`; an unbracketed bound is
reported with the side it lies on, :attr:`BoundResult.bracket`); each problem starts from the
decaying solution at the nearest speed solved so far (the first from the current
controller's own trajectory), and once more from the controller's trajectory when that
start fails the criterion by less than :data:`RETRY_BAND` (IPOPT's optima are local, and
the start decides which).

The default torque bound is the current controller's own peak |u| over the horizon of its
free vibration at its boundary speed (the damper's actuator ``max_input`` where it has one,
``max_input`` of the settings above both); for an input the controller does not drive (no
controller), the damper's stated limit (:meth:`ersa.Damper.input_limits`: the AMD's force
limit, the MEMD's half width, ERA's m_c e_c g). The bracket is widened by ``v_step``
steps, and beyond six of them by steps that double (:data:`MAX_DOUBLINGS`), so a bound far
from the controller's boundary is still found. For a damper whose control power needs the
inputs' rates (the MEMD: :func:`ersa.sim.openloop.has_input_power`) J9 of held inputs is
not defined: it is reported as None, and ``energy_weight`` must be 0. At the stable end of
each bracket, :func:`replay_check` compares the replay's final deck energy with the
optimiser's (issue 23: within 1 %, of max(E_opt(T), :data:`REPLAY_FLOOR` · E_deck(0))),
with the replay's own error from a replay at half its step; where they disagree, that
optimum is solved once more from itself and the better of the two kept (:func:`_polished`:
IPOPT's first optimum is not always its best). What the bound proves and
does not is in docs/design.md ("Optimal-control bound", "The replay check").
"""

from __future__ import annotations

import dataclasses
import math
import weakref
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ersa.analysis import ClassifierSettings, Threshold, find_threshold
from ersa.boundary import AMPLITUDES, BoundarySettings, flutter_boundary
from ersa.config import Config
from ersa.errors import InputError
from ersa.flutter.aeromodel import build_model
from ersa.models.damper import Damper
from ersa.models.system import BridgeModel
from ersa.sim.compiled import compiled_nlpsol
from ersa.sim.integrators import simulate
from ersa.sim.openloop import (
    SCHEMES,
    deck_energy,
    has_input_power,
    interval_function,
    simulate_inputs,
)
from ersa.sim.result import SimulationResult

__all__ = ["REPLAY_FLOOR", "REPLAY_TOLERANCE", "BoundResult", "BoundSettings", "OptimalRun",
           "ReplayCheck", "bound_solver", "energy_front", "optimal_bound", "replay_agrees",
           "replay_check", "solve_free_vibration", "table1_columns"]

_SOLVERS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()

RETRY_BAND = 1.5
"""A trial speed whose optimum leaves √(E_deck(T)/E_deck(0)) below this (but not below the
decay criterion), or where IPOPT stopped unconverged, is solved once more from the
controller's trajectory. On the example at
0.1745 rad, 45.15 m/s, one start ended at 0.97 and another at 0.88 (decays); at 46.15 m/s
the first start ended at 2.4 and the controller's at 2.9 (both unstable), at twice the
cost."""

REPLAY_TOLERANCE = 0.01
"""Issue 23: the replay's final deck energy within 1 % of the optimiser's."""

REPLAY_FLOOR = 1e-3
"""E_deck(T) below this share of E_deck(0) counts as at rest for :data:`REPLAY_TOLERANCE`:
the 1 % is taken of max(E_opt(T), REPLAY_FLOOR · E_deck(0)). Below it the optimiser's own
E(T) is not resolved: its shooting gaps (IPOPT's ``constr_viol_tol`` 1e-8), magnified by
the 60 s open loop, move it by up to 9.5e-7 E_deck(0) on the example (0.0349 rad,
54.35 m/s: the optimiser 5.9e-12, the replays at 0.003125 to 0.000390625 s and DOP853's
step 9.5148e-07 to 5 digits), while the replays converge to 1e-4 relative even at 1e-13.
So at rest the check allows 1e-5 E_deck(0), ten times that error and 8e4 times below the
decay criterion's ``decay_ratio``² = 0.81 (docs/design.md, "The replay check")."""

MAX_NODES = 100_000
"""Shooting nodes (intervals × substeps) the optimiser accepts: each is a state vector of
decision variables and a compiled step; the default is 2 400 (240 × 10)."""

LINEAR_WIDENINGS = 6
"""Widenings of the bound's bracket by ``v_step`` before they double."""

MAX_DOUBLINGS = 6
"""Widenings of the bound's bracket beyond the :data:`LINEAR_WIDENINGS` steps of
``v_step``, each twice the last (with 4 m/s steps: 8 to 256 m/s, up to 504 m/s beyond
the first 28 m/s)."""


@dataclass(frozen=True)
class BoundSettings:
    """Options of :func:`optimal_bound`.

    Parameters
    ----------
    horizon : float
        Length T of the free vibration the inputs are optimised over [s] (60 s as the
        issue's prototype).
    interval : float
        Length Δ of the control intervals (inputs held) [s].
    substeps : int
        Steps of the optimiser's integrator per interval, each a shooting node.
    method : str
        The optimiser's explicit Runge–Kutta step: "rk8" (DOP853's eighth-order step,
        12 stages) or "rk4". Over 60 s of open-loop input far above the flutter speed, the
        final state is extremely sensitive to the state along the way: on the example at
        0.0873 rad, 48.34 m/s, the largest singular value of ∂x(T)/∂x(t) along the optimal
        trajectory is 1e10 at t = 0 (a growth of about 0.38 1/s, the arms' coupling to the
        deck's motion; the deck alone grows at 0.049 1/s), so the optimiser's integration
        error reaches the final energy magnified, and the optimiser exploits it. With RK4
        at 0.0125 s it claimed 0.035 of E_deck(0) where the replays converge to 0.143
        (RK4 at 0.00625, 0.003125, 0.0015625 s: 0.167, 0.145, 0.143); the same inputs
        through DOP853's step at 0.025 s give 0.143298 (converged to 4e-5) for 12 stages per
        0.025 s, where RK4 needs 0.0015625 s (64 stages) for 6e-4 (docs/design.md,
        "Optimal-control bound").
    replay_dt : float
        Step of the compiled simulator (RK4) that replays the optimal inputs [s]; Δ must be
        a whole number of it. It must be fine for the same reason: the replay at 0.00625 s
        was 16 % off its converged final energy in the case above, at 0.0015625 s 6e-4.
    max_input, max_rate : tuple of float, optional
        Bounds |u_i| [input unit] and |u̇_i| [input unit/s], one value or one per input;
        None: the actuator's, and for ``max_input`` else the current controller's peak
        (the damper's stated limit for an input the controller does not drive).
    energy_weight : float
        W, the weight of J9 beside the deck's final energy [-] (both J/m).
    v_step : float
        Width of the first bracket above the controller's boundary, and of each widening
        step [m/s] (after six, the steps double: :func:`_bracket_and_bisect`).
    tol : float
        Bisection tolerance [m/s]: the final bracket's width; from a 4 m/s bracket, 0.1 m/s
        takes 8 trial speeds.
    max_iterations : int
        IPOPT's iteration budget per problem.
    boundary : BoundarySettings
        Settings of the current controller's boundary (:func:`ersa.flutter_boundary`).
    classifier : ClassifierSettings
        Its ``decay_ratio`` is the decay criterion (the boundary's, 0.9, by default).
    """

    horizon: float = 60.0
    interval: float = 0.25
    substeps: int = 10
    method: str = "rk8"
    replay_dt: float = 0.0015625
    max_input: tuple[float, ...] | None = None
    max_rate: tuple[float, ...] | None = None
    energy_weight: float = 0.0
    v_step: float = 4.0
    tol: float = 0.1
    max_iterations: int = 200
    boundary: BoundarySettings = field(default_factory=BoundarySettings)
    classifier: ClassifierSettings = field(default_factory=ClassifierSettings)

    def __post_init__(self) -> None:
        for name in ("horizon", "interval", "replay_dt", "v_step", "tol"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise InputError(f"{name} must be a positive number, got {value!r}", name)
        if not (math.isfinite(self.energy_weight) and self.energy_weight >= 0):
            raise InputError(f"energy_weight must be >= 0, got {self.energy_weight:g}",
                             "energy_weight")
        for name in ("substeps", "max_iterations"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise InputError(f"{name} must be a whole number >= 1, got {value!r}", name)
        if self.method not in SCHEMES:
            raise InputError(f"method must be one of {', '.join(sorted(SCHEMES))}, got "
                             f"{self.method!r}", "method")
        intervals = self.horizon / self.interval
        if abs(intervals - round(intervals)) > 1e-9 * intervals or round(intervals) < 4:
            raise InputError(f"the horizon {self.horizon:g} s must be a whole number (>= 4) of "
                             f"intervals {self.interval:g} s", ("horizon", "interval"))
        if round(intervals) > 5000:
            raise InputError(f"{round(intervals)} control intervals; the limit is 5000",
                             ("horizon", "interval"))
        if round(intervals) * self.substeps > MAX_NODES:
            raise InputError(f"{round(intervals)} intervals x {self.substeps} substeps = "
                             f"{round(intervals) * self.substeps} shooting nodes; the limit is "
                             f"{MAX_NODES}", "substeps")
        ratio = self.interval / self.replay_dt
        if ratio < 1 or abs(ratio - round(ratio)) > 1e-9 * ratio:
            raise InputError(f"the interval {self.interval:g} s must be a whole number of "
                             f"replay steps {self.replay_dt:g} s", ("interval", "replay_dt"))
        for name in ("max_input", "max_rate"):
            values = getattr(self, name)
            if values is not None and not (values and all(
                    math.isfinite(x) and x > 0 for x in values)):
                raise InputError(f"{name} must be positive numbers, got {values}", name)

    @property
    def n_intervals(self) -> int:
        return int(round(self.horizon / self.interval))


@dataclass(frozen=True, eq=False)
class OptimalRun:
    """One solved optimal control problem and its replay.

    Attributes
    ----------
    speed : float
        Wind speed v [m/s].
    states : numpy.ndarray
        (n_states, N + 1) at the interval boundaries, from the optimiser.
    inputs : numpy.ndarray
        (n_inputs, N) held inputs [input unit].
    final_energy : float
        E_deck(T) of the optimiser's trajectory [J/m].
    initial_energy : float
        E_deck(0) [J/m].
    replay : SimulationResult
        The inputs through the compiled simulator.
    unstable : bool
        The replay diverged, or √(E_deck(T)/E_deck(0)) ≥ ``classifier.decay_ratio``.
    solver_status : str
        IPOPT's return status.
    replay_final_energy : float
        E_deck(T) of the replay [J/m].
    solution : numpy.ndarray
        The optimiser's decision vector (states at every step's node, then the scaled
        inputs), the warm start of a neighbouring speed.
    iterations : int
        IPOPT's iterations.
    """

    speed: float
    states: np.ndarray
    inputs: np.ndarray
    final_energy: float
    initial_energy: float
    replay: SimulationResult
    unstable: bool
    solver_status: str
    replay_final_energy: float
    solution: np.ndarray = field(repr=False, default_factory=lambda: np.zeros(0))
    iterations: int = -1

    @property
    def J9(self) -> float:
        """Control energy ∫|W_c| dt of the replay [J/m] (Eq. 29)."""
        return self.replay.energy()


@dataclass(frozen=True)
class ReplayCheck:
    """The replay of one optimal solution against the optimiser's final deck energy.

    Attributes
    ----------
    relative : float
        |E_replay(T) − E_opt(T)| / E_opt(T) (inf where E_opt(T) is 0).
    in_e0 : float
        |E_replay(T) − E_opt(T)| / E_deck(0).
    step_error : float
        |E_replay(T) at ``replay_dt`` − at ``replay_dt`` / 2| / E_deck(0): the replay's own
        integration error (RK4: the finer replay is about 16 times closer).
    agrees : bool
        |E_replay(T) − E_opt(T)| ≤ :data:`REPLAY_TOLERANCE` · max(E_opt(T),
        :data:`REPLAY_FLOOR` · E_deck(0)) (:func:`replay_agrees`): issue 23's 1 %, of the
        energy where it is not negligible.
    """

    relative: float
    in_e0: float
    step_error: float
    agrees: bool


def replay_agrees(e_opt: float, e_replay: float, e0: float) -> bool:
    """|e_replay − e_opt| ≤ :data:`REPLAY_TOLERANCE` · max(e_opt, :data:`REPLAY_FLOOR` · e0)
    (energies in one unit, e.g. J/m): the 1 % of the final energy, or of the floor where
    the optimum has brought the deck to rest."""
    gap = abs(e_replay - e_opt)
    return bool(math.isfinite(gap) and gap <= REPLAY_TOLERANCE * max(e_opt, REPLAY_FLOOR * e0))


def replay_check(model: BridgeModel, run: OptimalRun, settings: BoundSettings
                 ) -> ReplayCheck:
    """Issue 23's replay check of ``run`` (:class:`ReplayCheck`), with one more replay of
    its inputs at half the step for the replay's own error."""
    e0, e_opt, e_rep = run.initial_energy, run.final_energy, run.replay_final_energy
    half = simulate_inputs(model, run.speed, run.replay.states[0], run.inputs,
                           settings.interval, settings.replay_dt / 2)
    e_half = math.inf if half.diverged else float(
        deck_energy(half.states[-1], model.state_names, model.section))
    gap = abs(e_rep - e_opt) if math.isfinite(e_rep) and not run.replay.diverged else math.inf
    return ReplayCheck(gap / e_opt if e_opt > 0 else math.inf, gap / e0,
                       abs(e_rep - e_half) / e0, replay_agrees(e_opt, e_rep, e0))



@dataclass(frozen=True, eq=False)
class BoundResult:
    """The bound at each α0 beside the current controller's boundary.

    ``replay_limited`` is True where, at the bracket's upper end, the optimiser's own
    trajectory decays and only its replay does not. The replay is the figure to trust
    there (it converges in its step, docs/design.md "The replay check"): the optimiser's
    E(T) is off by its shooting gaps, magnified by the open loop far above the deck's
    flutter speed. The bound is then what the inputs found achieve; whether other inputs
    decay above it is not known, so it is a lower estimate, set by the optimiser's
    accuracy rather than by the actuator.

    ``v_bound`` is the midpoint of the final bracket, None where none was found; then
    ``bracket`` and ``reason`` say on which side the bound lies. ``bracket`` is, per α0,
    (highest speed where the optimal inputs made the deck decay, lowest speed where they
    did not) [m/s], either None when no such speed was tried: ``(X, None)`` means "the
    bound is above X m/s" (the optimum still decays at the highest speed tried),
    ``(None, Y)`` "below Y m/s". ``reason`` is one line per α0 on the outcome.
    ``J9`` and the replay figures are those of the solution at ``bracket[i][0]``, the
    decaying solution nearest the bound, re-solved once from itself where its replay
    disagreed (:func:`_polished`; ``reason`` then says so) (:func:`replay_check`, the
    compiled simulator at
    ``replay_dt`` against the optimiser's own integrator): ``replay_mismatch``
    |E_replay(T) − E_opt(T)| / E_opt(T), ``replay_mismatch_e0`` the same difference over
    E_deck(0), ``replay_step_error`` |E_replay(T) at dt − at dt/2| / E_deck(0) (the
    replay's own error), ``replay_agrees`` the difference within :data:`REPLAY_TOLERANCE`
    of max(E_opt(T), :data:`REPLAY_FLOOR` · E_deck(0)). The relative figure means
    something only where E_opt(T) is not negligible against E_deck(0): where the optimum
    brings the deck to rest (1e-13 of E_deck(0) at 0.0349 rad on the example) it compares
    energies far below what the optimiser resolves (its shooting gaps, magnified, move
    its E(T) by up to 1e-6 E_deck(0)). ``evaluations`` counts the trial speeds per α0.
    """

    alpha0: tuple[float, ...]
    v_bound: tuple[float | None, ...]
    J9: tuple[float | None, ...]
    v_controller: tuple[float | None, ...]
    max_input: tuple[tuple[float, ...], ...]
    damper: str
    settings: BoundSettings
    evaluations: tuple[int, ...] = ()
    replay_mismatch: tuple[float | None, ...] = ()
    bracket: tuple[tuple[float | None, float | None], ...] = ()
    reason: tuple[str, ...] = ()
    replay_limited: tuple[bool, ...] = ()
    replay_mismatch_e0: tuple[float | None, ...] = ()
    replay_step_error: tuple[float | None, ...] = ()
    replay_agrees: tuple[bool | None, ...] = ()

    def summary(self) -> dict:
        """The figures ``ersa bound --json`` prints (``bracket`` as two-item lists; a
        non-finite replay figure as None)."""
        def finite(values):
            return [v if v is None or math.isfinite(v) else None for v in values]
        return {"alpha0": list(self.alpha0), "v_bound": list(self.v_bound),
                "J9": list(self.J9), "v_controller": list(self.v_controller),
                "bracket": [list(b) for b in self.bracket], "reason": list(self.reason),
                "replay_mismatch": finite(self.replay_mismatch),
                "replay_mismatch_e0": finite(self.replay_mismatch_e0),
                "replay_step_error": finite(self.replay_step_error),
                "replay_agrees": list(self.replay_agrees)}


def bound_solver(model: BridgeModel, settings: BoundSettings, weighted: bool = False
                 ) -> ca.Function:
    """The multiple-shooting NLP of ``model`` on ``settings``' grid as an IPOPT solver on
    compiled functions (:func:`ersa.sim.compiled.compiled_nlpsol`), cached per model: what
    :func:`optimal_bound` solves at each trial speed (public so that its build, a minute or
    more on a fresh cache, can be done, and timed, ahead). ``weighted``: J9 in the objective.

    Decision variables w = [vec(X); vec(S)]: the state at every step's node (N · substeps + 1
    of them, each a shooting node: the Jacobian and the Hessian of one step are small and
    compile in about a minute, where those of a whole interval took ten) and the held
    inputs S = u / u_max. Parameters p = [v, u_max (m), E_deck(x0), W]. Constraints
    g = [x_{j+1} − step(x_j, u_k, v); S_{k+1} − S_k], the first zero, the second within the
    rate limit (given per solve as bounds). A warm start is the primal solution of a
    neighbouring speed alone: its multipliers and a smaller initial barrier (``mu_init``
    1e-3) took more iterations on the example (33 against 23 from 44 to 44.5 m/s).
    """
    per_model = _SOLVERS.setdefault(model, {})
    key = (settings.horizon, settings.interval, settings.substeps, settings.method, weighted,
           settings.max_iterations)
    if key in per_model:
        return per_model[key]
    n, m, N, sub = model.n_states, len(model.input_names), settings.n_intervals, \
        settings.substeps
    K = N * sub
    step = interval_function(model, settings.interval / sub, 1, settings.method)
    x, u, v, p_ref = (ca.SX.sym("x", n), ca.SX.sym("u", m), ca.SX.sym("v"), ca.SX.sym("p_ref"))
    after, work = step(x, u, v, p_ref)
    # a function of the state alone where J9 is not weighted: the power's terms drop out
    node = ca.Function("bound_node", [x, u, v, p_ref], [after, work if weighted else 0])
    w = ca.MX.sym("w", n * (K + 1) + m * N)
    p = ca.MX.sym("p", 3 + m)
    X = ca.reshape(w[:n * (K + 1)], n, K + 1)
    S = ca.reshape(w[n * (K + 1):], m, N)
    speed, scale, e0, weight = p[0], p[1:1 + m], p[1 + m], p[2 + m]
    held = [k // sub for k in range(K)]  # interval k's input at each of its nodes
    U = ca.diag(scale) @ S[:, held]
    nxt, work = node.map(K)(X[:, :-1], U, speed, e0 / settings.interval)
    g = ca.vertcat(ca.vec(X[:, 1:] - nxt), ca.vec(S[:, 1:] - S[:, :-1]))
    objective = deck_energy(X[:, -1], model.state_names, model.section) / e0
    if weighted:
        objective = objective + weight * ca.sum2(work) / e0
    options = {"print_time": False, "calc_lam_p": False, "error_on_fail": False,
               "ipopt": {"print_level": 0, "sb": "yes", "max_iter": settings.max_iterations,
                         "tol": 1e-6, "acceptable_tol": 1e-4,
                         # the shooting gaps, unscaled: at IPOPT's 1e-4 they summed to a
                         # replay 6 % off the optimiser's final energy near the bound
                         "constr_viol_tol": 1e-8}}
    solver = compiled_nlpsol(f"bound_{model.damper_name}_{settings.method}_{K}", "ipopt",
                             {"x": w, "p": p, "f": objective, "g": g}, options)
    per_model[key] = solver
    return solver


def solve_free_vibration(model: BridgeModel, speed: float, x0: np.ndarray,
                         max_input: Sequence[float], settings: BoundSettings,
                         guess: tuple[np.ndarray, np.ndarray] | OptimalRun | None = None,
                         max_rate: Sequence[float] | None = None) -> OptimalRun:
    """The inputs within the limits that minimise E_deck(T) + W · J9 from x0 at ``speed``.

    Parameters
    ----------
    model : BridgeModel
    speed : float
        Mean wind speed v [m/s] (smooth flow).
    x0 : numpy.ndarray
        Initial state.
    max_input : sequence of float
        |u_i| bound per input [input unit].
    settings : BoundSettings
    guess : (states, inputs) or OptimalRun, optional
        Start: states (n, N · substeps + 1) at the step's nodes, e.g. a controller's run at
        the optimiser's step, or (n, N + 1) at the interval boundaries (held between
        them), and inputs (m, N); or the solution at another speed (a warm start). Else
        the state is held at x0 and the inputs are zero.
    max_rate : sequence of float, optional
        |u̇_i| bound per input [input unit/s].

    Returns
    -------
    OptimalRun
        With the replay through the compiled simulator and its verdict. A problem that
        IPOPT does not solve to its tolerance keeps its last iterate, clipped to the
        limits (the replay judges what those inputs do, so the verdict stays honest).
    """
    n, m, N, sub = model.n_states, len(model.input_names), settings.n_intervals, \
        settings.substeps
    K = N * sub
    x0 = np.asarray(x0, dtype=float).ravel()
    scale = np.asarray(max_input, dtype=float)
    e0 = deck_energy(x0, model.state_names, model.section)
    if not e0 > 0:
        raise InputError("the initial state holds no deck energy to remove", "x0")
    solver = bound_solver(model, settings, settings.energy_weight > 0)
    if isinstance(guess, OptimalRun):
        start = guess.solution
    else:
        if guess is None:
            states, inputs = np.repeat(x0[:, None], K + 1, axis=1), np.zeros((m, N))
        else:
            states, inputs = (np.asarray(a, dtype=float) for a in guess)
            if states.shape[1] == N + 1:
                states = np.repeat(states[:, :-1], sub, axis=1)
                states = np.hstack([states, np.asarray(guess[0])[:, -1:]])
        start = np.concatenate([states.T.ravel(),
                                np.clip(inputs / scale[:, None], -1, 1).T.ravel()])
    nw = n * (K + 1) + m * N
    lbx, ubx = np.full(nw, -np.inf), np.full(nw, np.inf)
    lbx[:n], ubx[:n] = x0, x0
    lbx[n * (K + 1):], ubx[n * (K + 1):] = -1.0, 1.0
    jump = np.full(m, np.inf) if max_rate is None else \
        np.asarray(max_rate, dtype=float) * settings.interval / scale
    lbg = np.concatenate([np.zeros(n * K), np.tile(-jump, N - 1)])
    ubg = np.concatenate([np.zeros(n * K), np.tile(jump, N - 1)])
    out = solver(x0=start, p=np.concatenate([[speed], scale, [e0, settings.energy_weight]]),
                 lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
    status = str(solver.stats().get("return_status", "failed"))
    solution = np.asarray(out["x"], dtype=float).ravel()
    nodes = solution[:n * (K + 1)].reshape(K + 1, n).T
    inputs = np.clip(solution[n * (K + 1):].reshape(N, m).T, -1, 1) * scale[:, None]
    if max_rate is not None and N > 1:
        inputs = _rate_limited(inputs, np.asarray(max_rate, dtype=float) * settings.interval)
    replay = simulate_inputs(model, speed, x0, inputs, settings.interval, settings.replay_dt)
    e_end = deck_energy(replay.states[-1], model.state_names, model.section)
    # the boundary's end/start amplitude rule (ClassifierSettings.decay_ratio) on the
    # energy's amplitude √E: the envelope fit of α is fooled by the fast wiggles that
    # bang-bang torques add (spurious extrema), the energy is not
    unstable = replay.diverged or not math.sqrt(e_end / e0) < settings.classifier.decay_ratio
    return OptimalRun(float(speed), nodes[:, ::sub], inputs,
                      deck_energy(nodes[:, -1], model.state_names, model.section), e0,
                      replay, bool(unstable), status, e_end, solution,
                      int(solver.stats().get("iter_count", -1)))


def _rate_limited(inputs: np.ndarray, max_jump: np.ndarray) -> np.ndarray:
    """Inputs whose jumps between intervals respect the rate limit (a last iterate may not)."""
    out = inputs.copy()
    for k in range(1, out.shape[1]):
        out[:, k] = np.clip(out[:, k], out[:, k - 1] - max_jump, out[:, k - 1] + max_jump)
    return out


def _per_input(values: Sequence[float] | None, m: int, name: str) -> tuple[float, ...] | None:
    if values is None:
        return None
    values = tuple(float(x) for x in values)
    if len(values) == 1:
        return values * m
    if len(values) != m:
        raise InputError(f"give one value or {m} (one per input), got {len(values)}", name)
    return values


def _controller_guess(model: BridgeModel, speed: float, x0: np.ndarray,
                      settings: BoundSettings) -> tuple[SimulationResult, np.ndarray,
                                                        np.ndarray]:
    """The current controller's free vibration at the optimiser's step (RK4): its states at
    every node (n, N · substeps + 1) and its inputs at the start of each interval (m, N)."""
    run = simulate(model, speed, settings.horizon, x0,
                   dt=settings.interval / settings.substeps)
    nodes = settings.n_intervals * settings.substeps
    index = np.minimum(np.arange(nodes + 1), len(run.time) - 1)
    states = run.states[index].T
    starts = index[:-1:settings.substeps]
    inputs = np.vstack([run[name][starts] for name in model.input_names])
    return run, states, inputs


def _input_label(damper: Damper) -> str:
    """The inputs with their units, e.g. ``M1, M2 [N m/m]``, for messages."""
    units = sorted(set(damper.input_units))
    return f"{', '.join(damper.inputs)} [{', '.join(units)}]"


def _controller_peak(model: BridgeModel, speed: float, x0: np.ndarray,
                     settings: BoundSettings, stated: Sequence[float | None],
                     alpha0: float, source: str) -> tuple[float, ...]:
    """The default bound of |u_i|: the controller's own peak over the horizon of its free
    vibration at ``speed`` (on the replay's step, as its boundary run measures it); where
    it applies none to an input (no controller), the damper's stated limit
    (:meth:`ersa.Damper.input_limits`)."""
    run = simulate(model, speed, settings.horizon, x0, dt=settings.replay_dt)
    peaks = [run.peak(name) for name in model.input_names]
    limit = tuple(p if p > 0 else s for p, s in zip(peaks, stated, strict=True))
    if None in limit or not min(limit) > 0:
        raise InputError(f"{source}: {model.damper_name}'s controller applies no input at "
                         f"alpha0 = {alpha0:g} rad and the damper states no limit of "
                         f"{_input_label(model.damper)}; give --max-input", "max_input")
    return tuple(float(x) for x in limit)


def _bracket_and_bisect(unstable: Callable[[float], bool], start: float,
                        settings: BoundSettings) -> Threshold:
    """:func:`ersa.analysis.find_threshold` from [start, start + v_step], widened by six
    steps of ``v_step`` and then by :data:`MAX_DOUBLINGS` steps that double
    (``growth="doubling"``; downwards to 1 m/s): on another bridge, or with a weak or
    absent controller, the bound may lie tens of m/s from the controller's boundary. An
    unbracketed search's reason says on which side the bound lies."""
    found = find_threshold(unstable, start, start + settings.v_step, tol=settings.tol,
                           max_expand=LINEAR_WIDENINGS + MAX_DOUBLINGS, lower_limit=1.0,
                           growth="doubling", doubling_after=LINEAR_WIDENINGS)
    if found.bracketed:
        return found
    verdicts = [unstable for _, unstable in found.evaluations]
    if not any(verdicts):
        reason = f"the optimal inputs still make the deck decay at {found.hi:.4g} m/s"
    elif all(verdicts):
        reason = f"no optimal inputs make the deck decay down to {found.lo:.4g} m/s"
    else:  # not reached by a bracketing search; kept honest
        reason = found.reason
    return dataclasses.replace(found, reason=reason)


def _polished(model: BridgeModel, run: OptimalRun, check: ReplayCheck, x0: np.ndarray,
              limit: Sequence[float], settings: BoundSettings,
              rate: Sequence[float] | None) -> tuple[OptimalRun, ReplayCheck, str]:
    """``run`` (decaying, its replay off the optimiser's final energy) solved once more from
    itself, kept where its replay leaves less energy: (run, its check, a reason clause).

    IPOPT restarts its barrier (``mu_init``) from the solution, which moves the inputs held
    at their bounds inside and can end in a better optimum. On the example with the tuned
    gains at 0.0873 rad, 47.85 m/s: the first optimum E_opt(T) 0.0526 E_deck(0), replay
    0.0533 (1.2 % off: the optimiser's shooting gaps of 4.7e-9, magnified by the open
    loop; the same inputs through its own eighth-order step without gaps give the
    replay's 0.05327), re-solved 7.6e-8, replay within 0.7 %. A second re-solve changed
    nothing there, nor did one at 48.35 m/s, where no start decays."""
    again = solve_free_vibration(model, run.speed, x0, limit, settings, run, rate)
    first = (f"E(T)/E(0) {run.final_energy / run.initial_energy:.3g}, replay "
             f"{run.replay_final_energy / run.initial_energy:.3g}")
    if again.unstable or not again.replay_final_energy < run.replay_final_energy:
        return run, check, (f"; at {run.speed:.3f} m/s the replay is off the optimiser "
                            f"({first}) and a re-solve from that optimum found no better")
    polished = replay_check(model, again, settings)
    return again, polished, (
        f"; at {run.speed:.3f} m/s the first optimum ({first}) was re-solved from itself: "
        f"E(T)/E(0) {again.final_energy / again.initial_energy:.3g}, replay "
        f"{again.replay_final_energy / again.initial_energy:.3g}")


def _sides(solved: dict) -> tuple[float | None, float | None]:
    """(highest decaying, lowest failing) speed of an unbracketed search: where every speed
    decayed only the first is known, where none did only the second."""
    decaying = [s for s, r in solved.items() if not r.unstable]
    failing = [s for s, r in solved.items() if r.unstable]
    return (max(decaying) if decaying else None, min(failing) if failing else None)


def optimal_bound(config: Config, damper: str | Damper | None = None,
                  alpha0s: Sequence[float] = AMPLITUDES,
                  settings: BoundSettings | None = None, *,
                  progress: Callable[[str], None] | None = None) -> BoundResult:
    """The optimal-control bound of the free-vibration boundary at each α0.

    Parameters
    ----------
    config : Config
    damper : str or Damper
        A damper with inputs; its controller gives the comparison boundary, the default
        torque bound and the first warm start.
    alpha0s : sequence of float
        Initial rotations [rad] (Table 1's by default).
    settings : BoundSettings, optional
    progress : callable, optional
        Called with one line per solved problem.

    Returns
    -------
    BoundResult
        ``v_bound`` is the midpoint of the final bracket; where no bracket was found it is
        None and ``bracket``/``reason`` say on which side the bound lies (above the highest
        speed tried, or below the lowest, 1 m/s); ``J9`` is that of the optimal
        solution at the highest decaying speed.
    """
    settings = settings or BoundSettings()
    damper_obj = config.resolve_damper(damper)
    if config.structure is not None:
        raise InputError(f"{config.source}: the bound works on section models; this "
                         "description has a span structure", "config")
    if damper_obj is None or not damper_obj.inputs:
        raise InputError(f"{config.source}: the bound needs a damper with inputs "
                         "(--damper NAME)", "damper")
    alpha0s = [float(a) for a in alpha0s]
    if not alpha0s or not all(math.isfinite(a) and 0 < abs(a) <= math.pi / 2 for a in alpha0s):
        raise InputError(f"the initial amplitudes must be non-zero finite rotations up to "
                         f"pi/2 rad, got {alpha0s}", "alpha0s")
    model = build_model(config, damper_obj)
    if settings.energy_weight > 0 and not has_input_power(model):
        raise InputError(f"{config.source}: {model.damper_name}'s control power needs the "
                         "rate of its inputs, which held inputs do not have; J9 cannot be "
                         "weighted (energy_weight 0)", "energy_weight")
    m = len(model.input_names)
    given = _per_input(settings.max_input, m, "max_input")
    actuator = getattr(damper_obj, "actuator", None)
    own = None if actuator is None else actuator.bound("max_input", m)
    rate = _per_input(settings.max_rate, m, "max_rate") or \
        (None if actuator is None else actuator.bound("max_rate", m))
    stated = damper_obj.input_limits(model.section)
    if given is None and own is None and damper_obj.controller is None and None in stated:
        # refused before the boundary's runs: nothing would give the missing bound
        raise InputError(f"{config.source}: {model.damper_name} has no controller, no "
                         f"actuator max_input and no stated limit of "
                         f"{_input_label(damper_obj)}; give --max-input", "max_input")
    say = progress or (lambda _line: None)
    controller = flutter_boundary(config, damper_obj, alpha0s, settings.boundary, workers=1)
    bounds, j9s, limits, counts, brackets, reasons, limited = [], [], [], [], [], [], []
    checks: list[ReplayCheck | None] = []
    for alpha0, v_c in zip(alpha0s, controller.v_crit, strict=True):
        x0 = model.initial_state(alpha=alpha0)
        start = v_c if v_c is not None else settings.boundary.v_range[0]
        limit = given or own or _controller_peak(model, start, x0, settings, stated, alpha0,
                                                 config.source)
        limits.append(limit)
        solved: dict[float, OptimalRun] = {}

        def unstable(speed: float, x0=x0, limit=limit, solved=solved, alpha0=alpha0) -> bool:
            # IPOPT finds local optima, and which one depends on the start: first the
            # nearest speed's decaying solution (few iterations), then, if that one fails
            # the criterion by less than RETRY_BAND or IPOPT did not converge, the
            # controller's own trajectory at this speed. A speed is unstable when no start
            # gives decaying inputs.
            decaying = [s for s, r in solved.items() if not r.unstable]
            starts: list = [solved[min(decaying, key=lambda s: abs(s - speed))]] \
                if decaying else []
            starts.append(None)
            best = None
            for guess in starts:
                if guess is None:
                    _, states, inputs = _controller_guess(model, speed, x0, settings)
                    guess = (states, inputs)
                run = solve_free_vibration(model, speed, x0, limit, settings, guess, rate)
                say(f"alpha0 {alpha0:g} rad, v {speed:.3f} m/s, from "
                    f"{'the controller' if isinstance(guess, tuple) else f'{guess.speed:.3f} m/s'}"
                    f": E(T)/E(0) {run.final_energy / run.initial_energy:.3g} (replay "
                    f"{run.replay_final_energy / run.initial_energy:.3g}), "
                    f"{'unstable' if run.unstable else 'decays'} ({run.solver_status}, "
                    f"{run.iterations} iterations)")
                if best is None or run.replay_final_energy < best.replay_final_energy:
                    best = run
                converged = run.solver_status in ("Solve_Succeeded",
                                                  "Solved_To_Acceptable_Level")
                if not run.unstable or (converged and (run.replay.diverged or math.sqrt(
                        run.replay_final_energy / run.initial_energy) > RETRY_BAND)):
                    break
            solved[speed] = best
            return best.unstable
        found = _bracket_and_bisect(unstable, start, settings)
        lo, hi = (found.lo, found.hi) if found.bracketed else _sides(solved)
        reason = found.reason if found.bracketed else f"no bound: {found.reason}"
        failed = None if hi is None else solved[hi]
        by_replay = failed is not None and math.sqrt(
            failed.final_energy / failed.initial_energy) < settings.classifier.decay_ratio
        if by_replay:
            reason += (f"; at {hi:.3f} m/s the optimiser's trajectory decays (E(T)/E(0) "
                       f"{failed.final_energy / failed.initial_energy:.3g}) and only its "
                       f"replay does not ({failed.replay_final_energy / failed.initial_energy:.3g}"
                       "): the optimiser's accuracy sets this bound, not the actuator")
        # the decaying solution nearest the bound: its J9 and replay are reported
        stable = None if lo is None else solved.get(lo)
        check = None if stable is None else replay_check(model, stable, settings)
        if check is not None and not check.agrees:
            stable, check, line = _polished(model, stable, check, x0, limit, settings, rate)
            solved[lo] = stable
            reason += line
            say(f"alpha0 {alpha0:g} rad: {line[2:]}")
        if not found.bracketed or by_replay:
            say(f"alpha0 {alpha0:g} rad: {reason}")
        limited.append(bool(by_replay))
        counts.append(len(solved))
        bounds.append(found.value)
        brackets.append((lo, hi))
        reasons.append(reason)
        # NaN where held inputs have no control power (has_input_power)
        j9s.append(None if stable is None or not math.isfinite(stable.J9) else stable.J9)
        checks.append(check)
        if check is not None and not check.agrees:
            say(f"alpha0 {alpha0:g} rad: the replay at {lo:.3f} m/s is "
                f"{check.in_e0:.3g} E_deck(0) off the optimiser's final energy")

    def each(name: str) -> tuple:
        return tuple(None if c is None else getattr(c, name) for c in checks)
    return BoundResult(tuple(alpha0s), tuple(bounds), tuple(j9s), tuple(controller.v_crit),
                       tuple(limits), model.damper_name, settings, tuple(counts),
                       each("relative"), tuple(brackets), tuple(reasons), tuple(limited),
                       each("in_e0"), each("step_error"), each("agrees"))


def energy_front(config: Config, damper: str | Damper | None, alpha0: float,
                 weights: Sequence[float], settings: BoundSettings | None = None, *,
                 progress: Callable[[str], None] | None = None) -> dict:
    """The speed–energy front at one α0: the bound and its J9 for each energy weight W.

    Returns
    -------
    dict
        ``{"alpha0", "energy_weight", "v_bound", "J9", "v_controller"}``, lists in the order
        of ``weights`` (``v_controller`` the current controller's boundary, one value).
    """
    settings = settings or BoundSettings()
    results = [optimal_bound(config, damper, [alpha0], dataclasses.replace(
        settings, energy_weight=float(w)), progress=progress) for w in weights]
    return {"alpha0": float(alpha0), "energy_weight": [float(w) for w in weights],
            "v_bound": [r.v_bound[0] for r in results], "J9": [r.J9[0] for r in results],
            "v_controller": results[0].v_controller[0] if results else None}


def table1_columns(config: Config, damper: str | Damper | None, controllers: dict,
                   alpha0s: Sequence[float] = AMPLITUDES,
                   settings: BoundSettings | None = None, *,
                   progress: Callable[[str], None] | None = None) -> dict:
    """Table 1 with a column per controller beside the bound (issue 23's four columns).

    Parameters
    ----------
    controllers : dict
        ``{label: controller description}`` of the further columns (the tuned gains, an
        ``nmpc`` controller); each gets its free-vibration boundary
        (:func:`ersa.flutter_boundary`, the bound's boundary settings).

    Returns
    -------
    dict
        ``{"alpha0": [...], "columns": {label: [v_crit or None, ...]}}``: the damper's own
        controller first (its label the damper's name), then ``controllers``, then
        ``"bound"``.
    """
    from ersa.models.system import replace_controller

    settings = settings or BoundSettings()
    damper_obj = config.resolve_damper(damper)
    bound = optimal_bound(config, damper_obj, alpha0s, settings, progress=progress)
    columns = {damper_obj.name: list(bound.v_controller)}
    for label, controller in controllers.items():
        other = replace_controller(damper_obj, controller, config.source)
        columns[label] = list(flutter_boundary(config, other, alpha0s, settings.boundary,
                                               workers=1).v_crit)
    columns["bound"] = list(bound.v_bound)
    return {"alpha0": list(bound.alpha0), "columns": columns}
