"""The nonlinear design stage: gains tuned on the free-vibration boundary and a scenario.

For dampers whose boundary depends on the amplitude (ERA: the arms' angles schedule the
gain and the gravity terms are nonlinear), no linear model sees the figure that matters.
This stage searches the gains of the damper's current controller directly on

- the free-vibration boundary v_i at the user's amplitudes α0,i (Section 3.3, Table 1's by
  default), found by the batched bisection of :mod:`ersa.boundary`, and
- the control energy J9 (Eq. 29) in a buffeting scenario (:mod:`ersa.scenarios`),

both computed with the compiled engine, and judged against the current controller
(v_ref,i, J9_ref) computed the same way. The problem is

    maximise min_i v_i / v_ref,i   subject to   J9 ≤ budget · J9_ref,

with the constraint as an exact penalty. The bisection makes the objective piecewise
constant on the scale of its tolerance, so the search is derivative-free (Nelder–Mead or
Powell, bounded evaluations), with a coarser bisection during the search and the exact
tolerance for the final figures, which come from :func:`ersa.boundary.flutter_boundary`
and :func:`ersa.scenarios.run_scenario` on the plain model (an independent check).

The gains are CasADi symbols of one parametric model (``build_model(...,
parameters=θ)``), so one compiled model serves every evaluation: θ are multipliers of the
start's gains (θ = 1 is the current controller), which keeps the simplex well scaled.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import casadi as ca
import numpy as np
from scipy import optimize

from ersa.analysis import classify_response, find_thresholds_batch
from ersa.boundary import AMPLITUDES, BoundarySettings, flutter_boundary
from ersa.config import Config
from ersa.design.parameters import gain_parameters, symbolic_controller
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
        Bisection tolerance [m/s] during the search; the final figures use
        ``boundary.tol``.
    boundary : BoundarySettings
        Duration, step and classifier of the free vibrations; its ``tol`` is the final one.
    scenario : Scenario
        The buffeting scenario of J9 (300 s at 35 m/s, Tu = 5 %).
    method : {"nelder-mead", "powell"}
    max_evaluations : int
        Most objective evaluations of the search.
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
    """

    alpha0: tuple[float, ...] = AMPLITUDES
    energy_budget: float = 0.9
    penalty: float = 5.0
    search_tol: float = 0.2
    boundary: BoundarySettings = field(default_factory=BoundarySettings)
    scenario: Scenario = field(default_factory=lambda: Scenario(turbulence_intensity=0.05))
    method: str = "nelder-mead"
    max_evaluations: int = 150
    initial_step: float = 0.2
    tie_weight: float = 0.0
    interpolate: bool = False
    finalists: int = 4

    def __post_init__(self) -> None:
        if self.method not in ("nelder-mead", "powell"):
            raise ErsaError(f"method must be nelder-mead or powell, got {self.method!r}")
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
        out = []
        for t, rate in zip(found, rates, strict=True):
            value = t.value
            r_lo, r_hi = rate.get(float(t.lo), math.nan), rate.get(float(t.hi), math.nan)
            if value is not None and self.settings.interpolate and r_lo < 0 < r_hi:
                # the zero of the envelope's growth rate, linear in the final bracket
                value = t.lo + (t.hi - t.lo) * (-r_lo) / (r_hi - r_lo)
            out.append(None if value is None else float(value))
        return tuple(out)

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
            raise ErsaError("the current controller's boundary was not bracketed at every "
                            "amplitude; widen the boundary's speed range")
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
    step = settings.initial_step
    while len(problem.history) < settings.max_evaluations:
        # restarts from the best point with a smaller simplex: the plateaus of the
        # bisection's resolution stall a single Nelder–Mead run
        budget = settings.max_evaluations - len(problem.history)
        start_theta = best[0].theta
        if settings.method == "nelder-mead":
            simplex = np.vstack([start_theta] + [start_theta + step * np.eye(n)[k]
                                                 for k in range(n)])
            optimize.minimize(objective, start_theta, method="Nelder-Mead",
                              options={"maxfev": budget, "initial_simplex": simplex,
                                       "xatol": 2e-3, "fatol": 1e-4})
        else:
            optimize.minimize(objective, start_theta, method="Powell",
                              options={"maxfev": budget, "xtol": 1e-3, "ftol": 1e-4})
        step *= 0.5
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
