"""The nonlinear design stage: gains tuned on the free-vibration boundary and a scenario.

For dampers whose boundary depends on the amplitude (ERA: the arms' angles schedule the
gain and the gravity terms are nonlinear), no linear model sees the figure that matters.
This stage searches the gains of the damper's current controller directly on

- the free-vibration boundary v_i at the user's amplitudes α0,i (Section 3.3, Table 1's by
  default), found by the batched bisection of :mod:`ersa.boundary`, and
- the control energy J9 (Eq. 29) in a buffeting scenario (:mod:`ersa.scenarios`),

both computed with the compiled engine, and judged against the current controller
(v_ref,i, J9_ref) computed the same way. The problem is

    maximise min_i v_i / v_ref,i   subject to   J9 ≤ budget · J9_ref.

By default (``objective="epigraph"``) it is solved in its epigraph form, with the budget
an explicit constraint:

    maximise t   over (θ, t)   subject to   v_i(θ) / v_ref,i ≥ t  (every i),
                                            J9(θ) / J9_ref ≤ budget,

by COBYLA (scipy), a trust-region method that models each constraint linearly from the
points it has seen: every amplitude short of the others is its own active constraint, so
the step is weighted by each one's shortfall instead of following the single worst one
(which is what stalls a search on min_i), and J9 is held at the budget rather than
traded through a penalty weight. It is restarted from its best point with half the trust
region while evaluations remain. The bisection makes v_i piecewise constant on the scale
of its tolerance; the trust region stops (``min_step``) well above the step at which that
staircase would mislead the linear models. On the paper's example it reached +2.0 % at
every amplitude of Table 1 at 0.90 J9 (docs/design.md), where the penalised Nelder–Mead
searches below reached +1.3–1.6 %.

The older searches remain as options. ``objective="rate"``: a Nelder–Mead phase on the
largest growth rate of the free vibrations' envelope at a speed a margin above the start's
boundary at each amplitude (one batch of runs per evaluation), then ``"boundary"``: a
derivative-free search (Nelder–Mead or Powell) on the bisected boundary with the budget as
an exact penalty. The final figures come from :func:`ersa.boundary.flutter_boundary` and
:func:`ersa.scenarios.run_scenario` on the plain model (an independent check), at the
exact tolerance.

The gains are CasADi symbols of one parametric model (``build_model(...,
parameters=θ)``), so one compiled model serves every evaluation: θ are multipliers of the
start's gains (θ = 1 is the current controller), which keeps the search well scaled.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ersa.analysis import classify_response, find_thresholds_batch
from ersa.boundary import AMPLITUDES, BoundarySettings, flutter_boundary
from ersa.config import Config
from ersa.design.parameters import gain_parameters, symbolic_controller
from ersa.design.tune import restarted_search
from ersa.errors import ErsaError
from ersa.flutter.aeromodel import build_model
from ersa.models.system import BridgeModel
from ersa.scenarios import Scenario, run_scenario
from ersa.sim.integrators import SimulationSettings, simulate, simulate_batch


@dataclass(frozen=True)
class NonlinearSettings:
    """Options of the nonlinear stage; the defaults are the example's study.

    Parameters
    ----------
    alpha0 : tuple of float
        Amplitudes [rad] of the boundary (Table 1's).
    energy_budget : float
        J9 may be at most this multiple of the current controller's.
    penalty : float
        Weight of the budget's excess in the objective (exact penalty).
    search_tol : float
        Bisection tolerance [m/s] during the search (0.05: a staircase of 0.1 % of the
        boundary, finer than the trust region's last steps); the final figures use
        ``boundary.tol``.
    boundary : BoundarySettings
        Duration, step and classifier of the free vibrations; its ``tol`` is the final one.
    scenario : Scenario
        The buffeting scenario of J9 (300 s at 35 m/s, Tu = 5 %).
    method : {"nelder-mead", "powell"}
    max_evaluations : int
        Most evaluations of the search on the bisected boundary (after the rate phase,
        if any).
    initial_step : float
        Relative size of the first simplex (Nelder–Mead) around the start (20 %: on the
        example it found more than 10 %); each restart from the best point halves it.
    tie_weight : float
        Weight of the mean ratio added to the min in the search's objective, to break
        the min's ties on the plateaus of the bisection's resolution (off by default: on
        the example it did not help).
    interpolate : bool
        During the search, take the boundary where the envelope's growth rate (of
        :func:`~ersa.analysis.classify_response`) crosses zero, linearly between the final
        bracket's ends, rather than the bracket's midpoint: the objective is then nearly
        continuous instead of constant on steps of the tolerance (off by default: near
        a limit cycle the rate misleads it). The final figures are the plain bisection's
        either way.
    finalists : int
        The best distinct points of the search that are scored again on the exact
        figures (the search's hold only to its tolerance); the best within the budget
        wins.
    objective : {"epigraph", "rate", "boundary"}
        ``"epigraph"`` (default): COBYLA on the epigraph form, J9's budget an explicit
        constraint (module docstring). ``"rate"``: first a Nelder–Mead phase on the
        largest envelope growth rate of the free vibrations at ``1 + rate_margin``
        times the start's boundary (one batch of runs per evaluation and continuous in
        θ), then the search on the bisected boundary from its best points;
        ``"boundary"``: that search alone (before issue 20: +1.3 % at 0.83 J9 in 150
        evaluations on the example; the rate phase reached +1.5 % at 0.90 J9 with
        80 + 30, +1.6 % with 80 + 60).
    rate_margin : float
        How far above the start's boundary the rate phase asks the vibrations to decay
        (3.5 %: of 2.5, 3.5 and 4.5 % on the example the best).
    rate_evaluations : int
        Most evaluations of the rate phase.
    trust_radius : float
        ``"epigraph"``: first trust-region radius of COBYLA, in the multipliers θ (0.5:
        on the example 0.1 stalled at +1.5 %, 0.3 at +1.7–2.1 %, 0.5 reached +3 %).
    min_step : float
        ``"epigraph"``: last trust-region radius; a restart halves the first one down to
        this.
    restart_factor : float
        ``"epigraph"``: each restart's first radius is the previous one's times this.
    budget_margin : float
        ``"epigraph"``: the search holds J9 ≤ (1 − budget_margin) · budget · J9_ref, so
        that COBYLA's tolerated violation of its constraints stays within the budget.
    """

    alpha0: tuple[float, ...] = AMPLITUDES
    energy_budget: float = 0.9
    penalty: float = 5.0
    search_tol: float = 0.05
    boundary: BoundarySettings = field(default_factory=BoundarySettings)
    scenario: Scenario = field(default_factory=lambda: Scenario(turbulence_intensity=0.05))
    method: str = "nelder-mead"
    max_evaluations: int = 90
    initial_step: float = 0.2
    tie_weight: float = 0.0
    interpolate: bool = False
    finalists: int = 4
    objective: str = "epigraph"
    rate_margin: float = 0.035
    rate_evaluations: int = 80
    trust_radius: float = 0.5
    min_step: float = 5e-3
    budget_margin: float = 1e-3
    restart_factor: float = 0.5

    def __post_init__(self) -> None:
        if self.method not in ("nelder-mead", "powell"):
            raise ErsaError(f"method must be nelder-mead or powell, got {self.method!r}")
        if self.objective not in ("epigraph", "rate", "boundary"):
            raise ErsaError("objective must be epigraph, rate or boundary, got "
                            f"{self.objective!r}")
        if not (0 < self.min_step <= self.trust_radius and 0 <= self.budget_margin < 1
                and 0 < self.restart_factor <= 1):
            raise ErsaError("need 0 < min_step <= trust_radius, 0 <= budget_margin < 1 and "
                            "0 < restart_factor <= 1")
        if not (self.energy_budget > 0 and self.search_tol > 0 and self.max_evaluations >= 1):
            raise ErsaError("energy_budget, search_tol and max_evaluations must be positive")
        if not self.alpha0:
            raise ErsaError("give at least one amplitude alpha0")


# ----------------------------------------------------------------- the evaluations
@dataclass(frozen=True, eq=False)
class Evaluation:
    """One point of the search."""

    theta: np.ndarray
    v_crit: tuple[float | None, ...]
    j9: float
    score: float          # min_i v_i / v_ref,i
    energy_ratio: float   # J9 / J9_ref
    objective: float


class StageProblem:
    """The boundary and J9 of any θ with one compiled parametric model."""

    def __init__(self, config: Config, damper, settings: NonlinearSettings) -> None:
        damper = config.resolve_damper(damper, default=True)
        if damper is None or damper.controller is None:
            raise ErsaError(f"{config.source}: the nonlinear stage starts from the damper's "
                            "current controller; give the damper a controller")
        self.config, self.damper, self.settings = config, damper, settings
        self.parameters = gain_parameters(damper.controller)
        theta = ca.SX.sym("theta", self.parameters.start.size)
        controlled = dataclasses.replace(
            damper,
            controller=symbolic_controller(damper, config.section, self.parameters, theta))
        self.model: BridgeModel = build_model(config, controlled, parameters=theta)
        self.sim = SimulationSettings(dt=settings.boundary.dt)
        self.wind = settings.scenario.wind()
        self.reference_v: np.ndarray | None = None
        self.reference_j9: float | None = None
        self.history: list[Evaluation] = []
        self.unbracketed: list[tuple[float, str]] = []

    def _state(self, theta: np.ndarray, **values: float) -> np.ndarray:
        x0 = self.model.initial_state(**values)
        x0[-theta.size:] = theta
        return x0

    def boundary(self, theta: np.ndarray, tol: float,
                 guess: Sequence[float] | None = None) -> tuple[float | None, ...]:
        """v_crit^c at every α0 for gains p0 ∘ θ, bisected to ``tol`` [m/s]."""
        b = self.settings.boundary
        alpha0 = self.settings.alpha0
        x0s = [self._state(np.asarray(theta, dtype=float), alpha=a) for a in alpha0]
        rates: list[dict[float, float]] = [{} for _ in alpha0]

        def unstable(speeds: np.ndarray) -> np.ndarray:
            live = np.flatnonzero(np.isfinite(speeds))
            runs = simulate_batch(self.model, speeds[live], b.duration,
                                  [x0s[i] for i in live], settings=self.sim)
            out = np.zeros(speeds.size, dtype=bool)
            for i, run in zip(live, runs, strict=True):
                response = classify_response(run.time, run["alpha"], run.diverged,
                                             b.classifier)
                out[i] = response.unstable
                if not run.diverged:
                    rates[i][float(speeds[i])] = response.growth_rate
            return out
        if guess is None:
            lo, hi, step = b.v_range[0], b.v_range[1], b.v_range[1] - b.v_range[0]
        else:  # a bracket of ±3 m/s about a known boundary saves bisection rounds
            g = np.asarray(guess, dtype=float)
            lo, hi, step = g - 3.0, g + 3.0, 6.0
        found = find_thresholds_batch(unstable, lo, hi, len(alpha0), tol=tol, step=step,
                                      max_expand=b.max_expand, lower_limit=1.0)
        self.unbracketed = [(a, t.reason) for a, t in zip(alpha0, found, strict=True)
                            if t.value is None]
        out = []
        for t, rate in zip(found, rates, strict=True):
            value = t.value
            r_lo, r_hi = rate.get(float(t.lo), math.nan), rate.get(float(t.hi), math.nan)
            if value is not None and self.settings.interpolate and r_lo < 0 < r_hi:
                # the zero of the envelope's growth rate, linear in the final bracket
                value = t.lo + (t.hi - t.lo) * (-r_lo) / (r_hi - r_lo)
            out.append(None if value is None else float(value))
        return tuple(out)

    def rates(self, theta: np.ndarray, speeds: Sequence[float]) -> np.ndarray:
        """The envelope's growth rate [1/s] of the free vibration from each α0 at its speed
        (a diverged run: the rate of its samples before it left its bounds, else 1/s; no
        oscillation: ±0.05 1/s by the classifier's verdict)."""
        b = self.settings.boundary
        theta = np.asarray(theta, dtype=float)
        x0s = [self._state(theta, alpha=a) for a in self.settings.alpha0]
        runs = simulate_batch(self.model, np.asarray(speeds, dtype=float), b.duration, x0s,
                              settings=self.sim)
        out = []
        for run in runs:
            response = classify_response(run.time, run["alpha"], run.diverged, b.classifier)
            if math.isfinite(response.growth_rate):
                out.append(response.growth_rate)
            elif run.diverged:
                out.append(1.0)
            else:
                out.append(0.05 if response.unstable else -0.05)
        return np.array(out)

    def energy(self, theta: np.ndarray) -> float:
        """J9 [J/m] of the scenario (the controlled run only)."""
        s = self.settings.scenario
        run = simulate(self.model, s.wind_speed, s.duration,
                       self._state(np.asarray(theta, dtype=float)), wind=self.wind.samples,
                       settings=SimulationSettings(dt=s.dt))
        return math.inf if run.diverged else run.energy("power")

    def reference(self) -> None:
        """v_ref and J9_ref of the current controller (θ = 1), with the search's tolerance."""
        one = np.ones(self.parameters.start.size)
        coarse = self.boundary(one, self.settings.search_tol)
        if any(v is None for v in coarse):
            where = "; ".join(f"alpha0 = {a:g}: {reason}" for a, reason in self.unbracketed)
            raise ErsaError(f"the start's boundary was not bracketed ({where}); the stage "
                            "needs a boundary at every amplitude (fewer or smaller --alpha0)")
        # again from the bracket every evaluation uses, so θ = 1 scores exactly 1
        self.centre = np.array(coarse, dtype=float)
        self.reference_v = np.array(self.boundary(one, self.settings.search_tol, coarse))
        self.reference_j9 = self.energy(one)

    def evaluate(self, theta: np.ndarray) -> Evaluation:
        """The penalised objective −min_i v_i/v_ref,i + penalty · excess of J9."""
        if self.reference_v is None:
            self.reference()
        theta = np.asarray(theta, dtype=float)
        s = self.settings
        j9 = self.energy(theta)
        ratio = j9 / self.reference_j9
        if not math.isfinite(ratio):
            v, score = (None,) * len(s.alpha0), -math.inf
        else:
            v = self.boundary(theta, s.search_tol, self.centre)
            ratios = [] if any(x is None for x in v) else \
                [x / r for x, r in zip(v, self.reference_v, strict=True)]
            score = min(ratios) if ratios else -math.inf
        # the mean ratio breaks the ties of the min on the bisection's plateaus
        objective = (-(score + s.tie_weight * float(np.mean(ratios)))
                     if math.isfinite(score) else 10.0) \
            + s.penalty * max(0.0, ratio - s.energy_budget if math.isfinite(ratio) else 10.0)
        evaluation = Evaluation(theta, v, j9, score, ratio, objective)
        self.history.append(evaluation)
        return evaluation


# ----------------------------------------------------------------- the stage
@dataclass(frozen=True, eq=False)
class NonlinearResult:
    """The tuned controller and the exact figures of it and of the start."""

    controller: object
    start: object
    alpha0: tuple[float, ...]
    v_crit: tuple[float | None, ...]
    reference_v_crit: tuple[float | None, ...]
    j9: float
    reference_j9: float
    evaluations: int
    seconds: float
    settings: NonlinearSettings

    @property
    def ratios(self) -> tuple[float, ...]:
        """v_i / v_ref,i at the final tolerance."""
        return tuple(v / r if v is not None and r else math.nan
                     for v, r in zip(self.v_crit, self.reference_v_crit, strict=True))

    @property
    def score(self) -> float:
        return min(self.ratios)

    @property
    def energy_ratio(self) -> float:
        return self.j9 / self.reference_j9

    @property
    def improved(self) -> bool:
        """At least as good as the start at every amplitude with no more J9."""
        return self.score >= 1.0 and self.energy_ratio <= 1.0

    def summary(self) -> dict:
        return {"controller": self.controller.to_table(), "alpha0": list(self.alpha0),
                "v_crit": list(self.v_crit), "reference_v_crit": list(self.reference_v_crit),
                "ratios": list(self.ratios), "score": self.score, "J9": self.j9,
                "reference_J9": self.reference_j9, "energy_ratio": self.energy_ratio,
                "energy_budget": self.settings.energy_budget, "improved": self.improved,
                "evaluations": self.evaluations, "seconds": self.seconds}


def nonlinear_stage(config: Config, damper=None, settings: NonlinearSettings | None = None, *,
                    workers: int | None = None,
                    progress: Callable[[str], None] | None = None) -> NonlinearResult:
    """Tune the gains of the damper's current controller on its boundary and J9.

    Parameters
    ----------
    config : Config
    damper : str or Damper, optional
        A damper with a controller (the file's only damper by default).
    settings : NonlinearSettings, optional
    workers : int, optional
        Processes of the final, exact boundaries (:func:`ersa.boundary.flutter_boundary`).
    progress : callable, optional
        Called with a line of text after each improvement.

    Returns
    -------
    NonlinearResult
        With the exact boundary (tolerance ``settings.boundary.tol``) and J9 of both the
        tuned controller and the start; if the search found nothing better than the
        start under the budget, the start itself.
    """
    settings = settings or NonlinearSettings()
    say = progress or (lambda _text: None)
    started = time.perf_counter()
    problem = StageProblem(config, damper, settings)
    problem.reference()
    say(f"start: boundary {np.round(problem.reference_v, 2).tolist()} m/s, "
        f"J9 {problem.reference_j9:.4g} J/m")
    best = [problem.evaluate(np.ones(problem.parameters.start.size))]

    def objective(theta: np.ndarray) -> float:
        evaluation = problem.evaluate(theta)
        if evaluation.objective < best[0].objective:
            best[0] = evaluation
            say(f"{len(problem.history)}: min ratio {evaluation.score:.4f}, J9 ratio "
                f"{evaluation.energy_ratio:.3f}")
        return evaluation.objective

    n = problem.parameters.start.size
    if settings.objective == "epigraph" and settings.max_evaluations >= n + 4:
        _epigraph_phase(problem, objective)
    else:  # (or too few evaluations for COBYLA's first model, n + 2 points of (θ, t))
        if settings.objective == "rate":
            _rate_phase(problem, best, say)
        # the tuner's derivative-free search (ersa.design.tune.restarted_search): restarts
        # from the best point with a smaller simplex, since the plateaus of the
        # bisection's resolution stall a single Nelder–Mead run
        restarted_search(objective, lambda: best[0].theta,
                         max_evaluations=settings.max_evaluations,
                         initial_step=settings.initial_step, method=settings.method,
                         count=lambda: len(problem.history))
    p0 = problem.parameters.start
    start = problem.damper.controller
    alpha0 = settings.alpha0

    def exact(controller) -> tuple[tuple[float | None, ...], float]:
        """The boundary at the final tolerance and J9, on the plain model (independent
        of the parametric one)."""
        d = dataclasses.replace(problem.damper, controller=controller)
        return (flutter_boundary(config, d, alpha0, settings.boundary, workers=workers).v_crit,
                run_scenario(config, d, settings.scenario).criteria["J9"])
    start_v, start_j9 = exact(start)
    # the search's figures hold to its tolerance: the best few candidates are judged on
    # the exact figures, and the best of those within the budget wins
    ranked = sorted(problem.history[1:], key=lambda e: e.objective)
    candidates = []
    for evaluation in ranked:
        if len(candidates) == settings.finalists:
            break
        if evaluation.objective >= problem.history[0].objective or any(
                np.allclose(evaluation.theta, c.theta) for c in candidates):
            continue
        candidates.append(evaluation)
    scored = []
    for evaluation in candidates:
        controller = problem.parameters.build([float(x) for x in p0 * evaluation.theta])
        v, j9 = exact(controller)
        ratios = [x / r if x is not None and r else -math.inf
                  for x, r in zip(v, start_v, strict=True)]
        scored.append((j9 / start_j9 <= settings.energy_budget, min(ratios), controller, v, j9))
    scored.sort(key=lambda item: (item[0], item[1]), reverse=True)
    if scored and scored[0][1] > -math.inf:
        _, _, tuned, tuned_v, tuned_j9 = scored[0]
    else:
        tuned, tuned_v, tuned_j9 = start, start_v, start_j9
    boundaries = {"tuned": tuned_v, "start": start_v}
    energies = {"tuned": tuned_j9, "start": start_j9}
    return NonlinearResult(tuned, start, alpha0, boundaries["tuned"], boundaries["start"],
                           energies["tuned"], energies["start"], len(problem.history),
                           time.perf_counter() - started, settings)


def tune_gains(config: Config, damper=None, *, alpha0: Sequence[float] = AMPLITUDES,
               boundary: BoundarySettings | None = None,
               energy_scenario: Scenario | None = None,
               progress: Callable[[str], None] | None = None, **_grid) -> NonlinearResult:
    """Deprecated: the ERA preset of the nonlinear stage (:func:`nonlinear_stage` from the
    damper's current controller, J9 at most the current's), which replaces the grid of
    LMI designs scored by their boundary that ``ersa.tune_gains`` was. The grid's
    arguments (``decay_rates``, ``u_maxes``, ``radii``) are accepted and ignored."""
    import warnings

    warnings.warn("ersa.tune_gains is deprecated: use ersa.design.nonlinear.nonlinear_stage "
                  "(ersa design --method tune for the linear tuning)", DeprecationWarning,
                  stacklevel=2)
    defaults = NonlinearSettings()
    settings = NonlinearSettings(
        alpha0=tuple(alpha0), energy_budget=1.0,
        boundary=boundary or defaults.boundary,
        scenario=energy_scenario or defaults.scenario)
    return nonlinear_stage(config, damper, settings, workers=1, progress=progress)


def _epigraph_phase(problem: StageProblem, objective: Callable[[np.ndarray], float]) -> None:
    """COBYLA on max t s.t. v_i(θ)/v_ref,i ≥ t and J9(θ)/J9_ref ≤ (1 − margin) budget
    (module docstring), restarted from the best point with half the trust region until
    ``max_evaluations`` are spent or the radius falls below ``min_step``. ``objective``
    evaluates a θ (:meth:`StageProblem.evaluate`) and keeps the record of the best."""
    from scipy import optimize

    s = problem.settings
    n, m = problem.parameters.start.size, len(s.alpha0)
    cap = (1.0 - s.budget_margin) * s.energy_budget
    figures: dict[tuple, tuple[np.ndarray, float]] = {}

    def figure(theta: np.ndarray) -> tuple[np.ndarray, float]:
        """The ratios v_i/v_ref,i and J9/J9_ref of θ, each θ evaluated once (COBYLA asks
        for the objective and the constraints at the same points, and moves t alone)."""
        key = tuple(np.round(np.asarray(theta, dtype=float), 12))
        if key not in figures:
            objective(np.asarray(key))
            e = problem.history[-1]
            if math.isfinite(e.score) and math.isfinite(e.energy_ratio):
                ratios = np.array([v / r for v, r in zip(e.v_crit, problem.reference_v,
                                                         strict=True)])
                figures[key] = (ratios, e.energy_ratio)
            else:  # unstable in the scenario, or no boundary bracketed: far infeasible
                figures[key] = (np.zeros(m), 10.0)
        return figures[key]

    constraints = [{"type": "ineq", "fun": lambda x: figure(x[:n])[0] - x[n]},
                   {"type": "ineq", "fun": lambda x: np.array([cap - figure(x[:n])[1]])}]
    radius = s.trust_radius
    # COBYLA needs n + 2 points before its first step, and t is a variable too
    while s.max_evaluations - len(problem.history) >= n + 3 and radius >= s.min_step:
        within = [e for e in problem.history
                  if math.isfinite(e.score) and e.energy_ratio <= s.energy_budget]
        start = max(within, key=lambda e: e.score) if within else problem.history[0]
        x0 = np.r_[start.theta, min(figure(start.theta)[0])]
        optimize.minimize(lambda x: -x[n], x0, method="COBYLA", constraints=constraints,
                          options={"rhobeg": radius, "tol": s.min_step, "catol": 1e-4,
                                   "maxiter": s.max_evaluations - len(problem.history)})
        radius *= s.restart_factor


def _rate_phase(problem: StageProblem, best: list, say: Callable[[str], None]) -> None:
    """Nelder–Mead on the largest envelope growth rate at (1 + margin) × the start's
    boundary at every amplitude, with J9's excess over the budget as an exact penalty:
    continuous in θ, where the bisected boundary is a staircase of its tolerance, and one
    batch of runs per evaluation instead of a bisection's rounds. Its best points are
    then scored on the bisected boundary (``best[0]`` and ``problem.history``)."""
    from scipy import optimize

    s = problem.settings
    targets = (1.0 + s.rate_margin) * problem.reference_v
    seen: list[tuple[float, np.ndarray]] = []

    def objective(theta: np.ndarray) -> float:
        ratio = problem.energy(theta) / problem.reference_j9
        if not math.isfinite(ratio):
            value = 10.0
        else:
            value = float(problem.rates(theta, targets).max()) \
                + s.penalty * 0.1 * max(0.0, ratio - s.energy_budget)
        seen.append((value, np.asarray(theta, dtype=float).copy()))
        return value

    n = problem.parameters.start.size
    theta0 = np.ones(n)
    simplex = np.vstack([theta0] + [theta0 + s.initial_step * np.eye(n)[k] for k in range(n)])
    optimize.minimize(objective, theta0, method="Nelder-Mead",
                      options={"maxfev": s.rate_evaluations, "initial_simplex": simplex,
                               "xatol": 1e-3, "fatol": 1e-5})
    seen.sort(key=lambda item: item[0])
    say(f"rate phase: {len(seen)} evaluations, least growth rate {seen[0][0]:.4g} 1/s at "
        f"{100 * s.rate_margin:g} % above the start's boundary")
    for value, theta in seen[:3]:  # the best few on the boundary itself
        if any(np.allclose(theta, e.theta) for e in problem.history):
            continue
        evaluation = problem.evaluate(theta)
        if evaluation.objective < best[0].objective:
            best[0] = evaluation
            say(f"{len(problem.history)}: min ratio {evaluation.score:.4f}, J9 ratio "
                f"{evaluation.energy_ratio:.3f} (rate {value:.4g} 1/s)")


# ----------------------------------------------------------------- ersa design --method boundary
def stage_settings(settings) -> NonlinearSettings:
    """The stage's settings from a :class:`~ersa.design.DesignSettings`: its amplitudes,
    budget, evaluations and the scenario and run length of its verification."""
    d = NonlinearSettings()
    return NonlinearSettings(
        alpha0=tuple(settings.alpha0), energy_budget=settings.energy_budget,
        boundary=dataclasses.replace(d.boundary, duration=settings.duration),
        scenario=Scenario(turbulence_intensity=settings.tu, duration=settings.duration),
        max_evaluations=settings.evaluations or d.max_evaluations,
        rate_evaluations=settings.evaluations or d.rate_evaluations)


def boundary_stage(config: Config, damper, candidates: dict, stage: NonlinearSettings,
                   progress: Callable[[str], None] | None = None, *,
                   workers: int | None = None) -> tuple[str, NonlinearResult, dict]:
    """The stage of ``ersa design --method boundary`` from the better of ``candidates``
    (label → controller: ``"current controller"``, ``"linear design"``).

    The linear design is the start only when its J9 is no higher than the current
    controller's and its boundary is higher at every amplitude (at the search's
    tolerance). Returns the start's label, the stage's result and its account
    (``status``, ``objective``, ``constraints`` and ``table``, the Table of the result
    beside the start's).
    """
    say = progress or (lambda _text: None)
    label = next(iter(candidates))
    if len(candidates) == 2:
        label = _better_start(config, damper, candidates, stage, say)
    start = dataclasses.replace(damper, controller=candidates[label])
    counts = {"epigraph": f"COBYLA on the epigraph form, up to {stage.max_evaluations}",
              "rate": f"{stage.rate_evaluations} + {stage.max_evaluations}",
              "boundary": f"{stage.max_evaluations}"}[stage.objective]
    say(f"boundary stage from the {label}: {counts} evaluations, J9 <= "
        f"{stage.energy_budget:g} x the start's")
    result = nonlinear_stage(config, start, stage, workers=workers, progress=say)
    constraints = [_row(f"J9 / J9 of the start (Tu {stage.scenario.turbulence_intensity:g}, "
                        f"{stage.scenario.duration:g} s)", result.energy_ratio,
                        stage.energy_budget, lower=False)]
    constraints += [_row(f"boundary / start's at alpha0 = {a:g}", r, 1.0, lower=True)
                    for a, r in zip(result.alpha0, result.ratios, strict=True)]
    table = {**result.summary(), "start": label}
    del table["controller"]
    account = {"status": "start kept" if result.controller is result.start else "improved",
               "objective": {"name": "least ratio of the free-vibration boundary to the "
                                     "start's", "value": result.score},
               "constraints": tuple(constraints), "table": table}
    return label, result, account


def _row(name: str, value: float, bound: float, lower: bool) -> dict:
    met = value >= bound if lower else value <= bound
    return {"name": name, "model": "nonlinear", "value": float(value), "bound": float(bound),
            "met": bool(met), "active": bool(abs(value - bound) <= 1e-3 * abs(bound))}


def _better_start(config: Config, damper, candidates: dict, stage: NonlinearSettings,
                  say: Callable[[str], None]) -> str:
    """The current controller, unless the linear design has no more J9 and a higher
    boundary at every amplitude (at the search's tolerance)."""
    figures = {}
    for label, controller in candidates.items():
        d = dataclasses.replace(damper, controller=controller)
        j9 = run_scenario(config, d, stage.scenario).criteria["J9"]
        figures[label] = [j9, None]
    (cur, lin) = ("current controller", "linear design")
    if not figures[lin][0] <= figures[cur][0]:
        say(f"start: the current controller (the linear design's J9 is "
            f"{figures[lin][0] / figures[cur][0]:.3g} x its)")
        return cur
    coarse = dataclasses.replace(stage.boundary, tol=stage.search_tol)
    v = {label: flutter_boundary(config, dataclasses.replace(damper, controller=c),
                                 stage.alpha0, coarse).v_crit
         for label, c in candidates.items()}
    better = all(a is not None and (b is None or a > b)
                 for a, b in zip(v[lin], v[cur], strict=True))
    say(f"start: the {lin if better else cur} (boundary {v[lin]} against {v[cur]} m/s)")
    return lin if better else cur
